name: static-305-studio
world:
  seed: 305
  template: studio
queries:
- kind: name
  target:
    category: tennis ball
  text: tennis ball
- kind: name
  target:
    category: pitcher
  text: pitcher
- kind: synonym
  target:
    category: toy airplane
  text: model airplane
- kind: colour
  target:
    object: rubiks_cube_01
  text: the yellow rubiks cube
- kind: description
  target:
    category: remote control
  text: a device to change TV channels
- kind: image
  target:
    category: tissue box
  image:
    category: tissue box
    variant: blue
    seed: 580
- kind: name
  target:
    category: bowl
  text: bowl
- kind: colour
  target:
    object: soccer_ball_01
  text: the white soccer ball
- kind: synonym
  target:
    category: hammer
  text: mallet
- kind: image
  target:
    category: cushion
  image:
    category: cushion
    variant: red
    seed: 826
