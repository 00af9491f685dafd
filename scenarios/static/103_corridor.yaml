name: static-103-corridor
world:
  seed: 103
  template: corridor
queries:
- kind: name
  target:
    category: orange
  text: orange
- kind: name
  target:
    category: bottle
  text: bottle
- kind: synonym
  target:
    category: apple
  text: fruit
- kind: colour
  target:
    object: alarm_clock_01
  text: the white alarm clock
- kind: description
  target:
    category: mug
  text: something to drink coffee or tea from
- kind: image
  target:
    category: remote control
  image:
    category: remote control
    variant: black
    seed: 23
- kind: name
  target:
    category: lemon
  text: lemon
- kind: colour
  target:
    object: bowl_01
  text: the green bowl
- kind: synonym
  target:
    category: potted plant
  text: plant
- kind: image
  target:
    category: toy airplane
  image:
    category: toy airplane
    variant: red
    seed: 797
