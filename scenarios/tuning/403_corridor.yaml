name: tuning-403-corridor
world:
  seed: 403
  template: corridor
queries:
- kind: name
  target:
    category: bowl
  text: bowl
- kind: name
  target:
    category: remote control
  text: remote control
- kind: synonym
  target:
    category: shoe
  text: trainer
- kind: colour
  target:
    object: tennis_ball_02
  text: the yellow tennis ball
- kind: description
  target:
    category: alarm clock
  text: a clock that wakes you up
- kind: image
  target:
    category: scissors
  image:
    category: scissors
    variant: orange
    seed: 997
- kind: name
  target:
    category: soccer ball
  text: soccer ball
- kind: colour
  target:
    object: frying_pan_01
  text: the red frying pan
- kind: synonym
  target:
    category: hammer
  text: mallet
- kind: image
  target:
    category: mug
  image:
    category: mug
    variant: pybullet-white
    seed: 575
events:
- action: move
  at: after_exploration
  object: tennis_ball_02
  seed: 928
- action: move
  at: after_exploration
  object: remote_control_01
  seed: 134
- action: move
  at: after_exploration
  object: mug_01
  seed: 115
- action: move
  at: before_query
  query: 6
  object: soccer_ball_01
  seed: 507
- action: move
  at: during_query
  query: 8
  after_s: 5.0
  object: hammer_01
  seed: 811
