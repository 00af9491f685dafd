name: dynamic-205-studio
world:
  seed: 205
  template: studio
queries:
- kind: name
  target:
    category: scissors
  text: scissors
- kind: name
  target:
    category: remote control
  text: remote control
- kind: synonym
  target:
    category: toy airplane
  text: toy plane
- kind: colour
  target:
    object: table_lamp_01
  text: the yellow table lamp
- kind: description
  target:
    category: spatula
  text: a kitchen utensil for flipping food
- kind: image
  target:
    category: cushion
  image:
    category: cushion
    variant: blue
    seed: 477
- kind: name
  target:
    category: bottle
  text: bottle
- kind: colour
  target:
    object: apple_01
  text: the green apple
- kind: synonym
  target:
    category: tissue box
  text: tissues
- kind: image
  target:
    category: mug
  image:
    category: mug
    variant: pybullet-white
    seed: 261
events:
- action: move
  at: after_exploration
  object: cushion_01
  seed: 562
- action: move
  at: after_exploration
  object: table_lamp_01
  seed: 749
- action: move
  at: after_exploration
  object: scissors_01
  seed: 412
- action: move
  at: before_query
  query: 6
  object: bottle_01
  seed: 246
- action: move
  at: during_query
  query: 8
  after_s: 5.0
  object: tissue_box_01
  seed: 305
