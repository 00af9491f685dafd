name: static-101-two_room
world:
  seed: 101
  template: two_room
queries:
- kind: name
  target:
    category: banana
  text: banana
- kind: name
  target:
    category: book
  text: book
- kind: synonym
  target:
    category: rubiks cube
  text: cube puzzle
- kind: colour
  target:
    object: can_01
  text: the silver can
- kind: description
  target:
    category: bottle
  text: a container for a drink
- kind: image
  target:
    category: tissue box
  image:
    category: tissue box
    variant: white
    seed: 759
- kind: name
  target:
    category: potted plant
  text: potted plant
- kind: colour
  target:
    object: toy_airplane_02
  text: the blue toy airplane
- kind: synonym
  target:
    category: bowl
  text: salad bowl
- kind: image
  target:
    category: orange
  image:
    category: orange
    variant: orange
    seed: 994
