name: static-102-studio
world:
  seed: 102
  template: studio
queries:
- kind: name
  target:
    category: cereal box
  text: cereal box
- kind: name
  target:
    category: hammer
  text: hammer
- kind: synonym
  target:
    category: rubiks cube
  text: puzzle cube
- kind: colour
  target:
    object: vase_01
  text: the blue vase
- kind: description
  target:
    category: potted plant
  text: a plant growing in a pot
- kind: image
  target:
    category: cushion
  image:
    category: cushion
    variant: blue
    seed: 972
- kind: name
  target:
    category: table lamp
  text: table lamp
- kind: colour
  target:
    object: plate_01
  text: the white plate
- kind: synonym
  target:
    category: bowl
  text: dish
- kind: image
  target:
    category: toy airplane
  image:
    category: toy airplane
    variant: red
    seed: 955
