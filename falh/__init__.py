"""Find Anything Like Humans: perception memory, coarse localization and fine search.

Takes RGB-D frames and poses; imports nothing from robot_sim, navigation, scenarios or pybullet
(tests/falh/test_dependency_rule.py enforces it). Modules (imported explicitly, so that
`falh.errors` stays cheap for the CLI):
  geometry       SE3 / Pose2D helpers; the only body <-> optical frame conversion
  frames         RGBDFrame, validated at construction
  config         FalhConfig (every default, with reasons), PRESETS, config_from_dict
  registry       name -> factory registries
  perception     backend interfaces + registries, equation (1) merge, crops, PerceptionPipeline,
                 deterministic "test-*" doubles
  memory         grid memory (Gamma(p), overwrite policy), snapshots, equation (3), save / load
  memory_thread  MemoryThread: latest-frame queue, snapshots, failures raised to the owner
  localize       CoarseLocalizer, Candidate, VisitPlan, equation (4) exact / heuristic order
  fine_search    FineSearch, equation (5) lifting, Goal3D, FineResult
  bench          the memory benchmark behind `falh-sim bench memory`
"""
