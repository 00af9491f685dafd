name: dynamic-205-studio
world:
  seed: 205
  template: studio
queries:
- kind: name
  target:
    category: teddy bear
  text: teddy bear
- kind: name
  target:
    category: tissue box
  text: tissue box
- kind: synonym
  target:
    category: cushion
  text: pillow
- kind: colour
  target:
    object: laundry_basket_01
  text: the white laundry basket
- kind: description
  target:
    category: spray bottle
  text: a bottle of cleaning liquid
- kind: image
  target:
    category: toy airplane
  image:
    category: toy airplane
    variant: red
    seed: 261
- kind: name
  target:
    category: spatula
  text: spatula
- kind: colour
  target:
    object: bottle_01
  text: the white bottle
- kind: synonym
  target:
    category: apple
  text: fruit
- kind: image
  target:
    category: soccer ball
  image:
    category: soccer ball
    variant: white
    seed: 261
events:
- action: move
  at: after_exploration
  object: toy_airplane_01
  seed: 562
- action: move
  at: after_exploration
  object: laundry_basket_01
  seed: 749
- action: move
  at: after_exploration
  object: teddy_bear_01
  seed: 412
- action: move
  at: before_query
  query: 6
  object: spatula_01
  seed: 246
- action: move
  at: during_query
  query: 8
  after_s: 5.0
  object: apple_01
  seed: 305
