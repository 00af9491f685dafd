name: static-303-corridor
world:
  seed: 303
  template: corridor
queries:
- kind: name
  target:
    category: tennis ball
  text: tennis ball
- kind: name
  target:
    category: lemon
  text: lemon
- kind: synonym
  target:
    category: potted plant
  text: houseplant
- kind: colour
  target:
    object: power_drill_01
  text: the yellow power drill
- kind: description
  target:
    category: hammer
  text: a tool for driving nails
- kind: image
  target:
    category: plate
  image:
    category: plate
    variant: blue
    seed: 505
- kind: name
  target:
    category: keyboard
  text: keyboard
- kind: colour
  target:
    object: mug_01
  text: the blue mug
- kind: synonym
  target:
    category: can
  text: tin
- kind: image
  target:
    category: table lamp
  image:
    category: table lamp
    variant: yellow-shade
    seed: 287
