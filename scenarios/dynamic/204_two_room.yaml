name: dynamic-204-two_room
world:
  seed: 204
  template: two_room
queries:
- kind: name
  target:
    category: plate
  text: plate
- kind: name
  target:
    category: laptop
  text: laptop
- kind: synonym
  target:
    category: rubiks cube
  text: cube puzzle
- kind: colour
  target:
    object: towel_01
  text: the blue towel
- kind: description
  target:
    category: remote control
  text: a device to change TV channels
- kind: image
  target:
    category: orange
  image:
    category: orange
    variant: small
    seed: 845
- kind: name
  target:
    category: table lamp
  text: table lamp
- kind: colour
  target:
    object: vase_01
  text: the white vase
- kind: synonym
  target:
    category: power drill
  text: cordless drill
- kind: image
  target:
    category: tissue box
  image:
    category: tissue box
    variant: blue
    seed: 624
events:
- action: move
  at: after_exploration
  object: vase_01
  seed: 798
- action: move
  at: after_exploration
  object: tissue_box_01
  seed: 828
- action: move
  at: after_exploration
  object: orange_01
  seed: 318
- action: move
  at: before_query
  query: 6
  object: table_lamp_01
  seed: 762
- action: move
  at: during_query
  query: 8
  after_s: 5.0
  object: power_drill_01
  seed: 333
