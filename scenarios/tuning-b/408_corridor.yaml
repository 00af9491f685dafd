name: tuning-b-408-corridor
world:
  seed: 408
  template: corridor
queries:
- kind: name
  target:
    category: soccer ball
  text: soccer ball
- kind: name
  target:
    category: towel
  text: towel
- kind: synonym
  target:
    category: rubber duck
  text: toy duck
- kind: colour
  target:
    object: pitcher_01
  text: the white pitcher
- kind: description
  target:
    category: rubiks cube
  text: a colourful puzzle toy
- kind: image
  target:
    category: spray bottle
  image:
    category: spray bottle
    variant: blue
    seed: 960
- kind: name
  target:
    category: laundry basket
  text: laundry basket
- kind: colour
  target:
    object: toy_airplane_01
  text: the blue toy airplane
- kind: synonym
  target:
    category: cushion
  text: throw pillow
- kind: image
  target:
    category: tissue box
  image:
    category: tissue box
    variant: blue
    seed: 72
events:
- action: move
  at: after_exploration
  object: toy_airplane_01
  seed: 15
- action: move
  at: after_exploration
  object: rubber_duck_01
  seed: 86
- action: move
  at: after_exploration
  object: pitcher_01
  seed: 82
- action: move
  at: before_query
  query: 6
  object: laundry_basket_01
  seed: 973
- action: move
  at: during_query
  query: 8
  after_s: 5.0
  object: cushion_01
  seed: 976
