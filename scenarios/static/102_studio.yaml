name: static-102-studio
world:
  seed: 102
  template: studio
queries:
- kind: name
  target:
    category: cushion
  text: cushion
- kind: name
  target:
    category: cereal box
  text: cereal box
- kind: synonym
  target:
    category: plate
  text: dinner plate
- kind: colour
  target:
    object: vase_01
  text: the blue vase
- kind: description
  target:
    category: soccer ball
  text: a ball for playing football
- kind: image
  target:
    category: remote control
  image:
    category: remote control
    variant: grey
    seed: 955
- kind: name
  target:
    category: hammer
  text: hammer
- kind: colour
  target:
    object: table_lamp_01
  text: the white table lamp
- kind: synonym
  target:
    category: potted plant
  text: houseplant
- kind: image
  target:
    category: bowl
  image:
    category: bowl
    variant: white
    seed: 126
