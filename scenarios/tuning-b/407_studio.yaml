name: tuning-b-407-studio
world:
  seed: 407
  template: studio
queries:
- kind: name
  target:
    category: rubiks cube
  text: rubiks cube
- kind: name
  target:
    category: toy airplane
  text: toy airplane
- kind: synonym
  target:
    category: teddy bear
  text: stuffed bear
- kind: colour
  target:
    object: tennis_ball_01
  text: the yellow tennis ball
- kind: description
  target:
    category: spatula
  text: a kitchen utensil for flipping food
- kind: image
  target:
    category: vase
  image:
    category: vase
    variant: white-short
    seed: 65
- kind: name
  target:
    category: power drill
  text: power drill
- kind: colour
  target:
    object: laundry_basket_01
  text: the white laundry basket
- kind: synonym
  target:
    category: table lamp
  text: reading lamp
- kind: image
  target:
    category: pitcher
  image:
    category: pitcher
    variant: blue
    seed: 3
events:
- action: move
  at: after_exploration
  object: teddy_bear_01
  seed: 472
- action: move
  at: after_exploration
  object: rubiks_cube_01
  seed: 614
- action: move
  at: after_exploration
  object: tennis_ball_01
  seed: 301
- action: move
  at: before_query
  query: 6
  object: power_drill_01
  seed: 413
- action: move
  at: during_query
  query: 8
  after_s: 5.0
  object: table_lamp_01
  seed: 853
