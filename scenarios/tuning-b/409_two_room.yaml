name: tuning-b-409-two_room
world:
  seed: 409
  template: two_room
queries:
- kind: name
  target:
    category: potted plant
  text: potted plant
- kind: name
  target:
    category: spatula
  text: spatula
- kind: synonym
  target:
    category: spray bottle
  text: detergent
- kind: colour
  target:
    object: banana_01
  text: the yellow banana
- kind: description
  target:
    category: rubiks cube
  text: a colourful puzzle toy
- kind: image
  target:
    category: lemon
  image:
    category: lemon
    variant: green
    seed: 48
- kind: name
  target:
    category: can
  text: can
- kind: colour
  target:
    object: remote_control_01
  text: the grey remote control
- kind: synonym
  target:
    category: keyboard
  text: computer keyboard
- kind: image
  target:
    category: power drill
  image:
    category: power drill
    variant: yellow
    seed: 809
events:
- action: move
  at: after_exploration
  object: banana_01
  seed: 249
- action: move
  at: after_exploration
  object: rubiks_cube_01
  seed: 803
- action: move
  at: after_exploration
  object: lemon_01
  seed: 905
- action: move
  at: before_query
  query: 6
  object: can_01
  seed: 459
- action: move
  at: during_query
  query: 8
  after_s: 5.0
  object: keyboard_01
  seed: 209
