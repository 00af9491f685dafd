name: tuning-b-406-two_room
world:
  seed: 406
  template: two_room
queries:
- kind: name
  target:
    category: alarm clock
  text: alarm clock
- kind: name
  target:
    category: cereal box
  text: cereal box
- kind: synonym
  target:
    category: tissue box
  text: tissues
- kind: colour
  target:
    object: bottle_02
  text: the green bottle
- kind: description
  target:
    category: can
  text: a metal food container
- kind: image
  target:
    category: orange
  image:
    category: orange
    variant: orange
    seed: 922
- kind: name
  target:
    category: cushion
  text: cushion
- kind: colour
  target:
    object: remote_control_01
  text: the black remote control
- kind: synonym
  target:
    category: mug
  text: coffee mug
- kind: image
  target:
    category: tennis ball
  image:
    category: tennis ball
    variant: yellow
    seed: 50
events:
- action: move
  at: after_exploration
  object: tennis_ball_01
  seed: 537
- action: move
  at: after_exploration
  object: cereal_box_01
  seed: 277
- action: move
  at: after_exploration
  object: orange_01
  seed: 98
- action: move
  at: before_query
  query: 6
  object: cushion_01
  seed: 804
- action: move
  at: during_query
  query: 8
  after_s: 5.0
  object: mug_01
  seed: 707
