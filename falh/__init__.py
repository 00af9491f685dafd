"""Find Anything Like Humans: perception memory, coarse localization and fine search.

Takes RGB-D frames and poses; imports nothing from robot_sim, navigation, scenarios or pybullet.
"""
