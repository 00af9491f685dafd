# The README's main job: a small dynamic scenario end to end (falh-sim demo).
# Two-room flat (seed 201); the robot explores, then objects move and it is asked to find things,
# including ones that moved after it last saw them.
name: demo
world: {seed: 201, template: two_room}
explore: {mode: autonomous, time_limit_s: 180}
queries:
  - {text: something to drink coffee or tea from, kind: description, target: {category: mug}}
  - {text: scrubber, kind: synonym, target: {category: sponge}}
  - {text: the green bowl, kind: colour, target: {object: bowl_01}}
  - {image: {category: cushion, variant: blue, seed: 984}, kind: image, target: {category: cushion}}
  - {text: can, kind: name, target: {category: can}}
events:
  - {action: move, at: after_exploration, object: mug_01, seed: 819}
  - {action: move, at: after_exploration, object: sponge_01, seed: 798}
  - {action: move, at: during_query, query: 4, after_s: 5.0, object: can_01, seed: 401}
