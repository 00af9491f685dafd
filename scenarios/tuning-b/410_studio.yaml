name: tuning-b-410-studio
world:
  seed: 410
  template: studio
queries:
- kind: name
  target:
    category: table lamp
  text: table lamp
- kind: name
  target:
    category: rubber duck
  text: rubber duck
- kind: synonym
  target:
    category: book
  text: hardcover
- kind: colour
  target:
    object: spray_bottle_01
  text: the blue spray bottle
- kind: description
  target:
    category: bowl
  text: a round container for soup or cereal
- kind: image
  target:
    category: backpack
  image:
    category: backpack
    variant: red
    seed: 497
- kind: name
  target:
    category: teddy bear
  text: teddy bear
- kind: colour
  target:
    object: rubiks_cube_01
  text: the yellow rubiks cube
- kind: synonym
  target:
    category: power drill
  text: drill
- kind: image
  target:
    category: sponge
  image:
    category: sponge
    variant: green
    seed: 218
events:
- action: move
  at: after_exploration
  object: spray_bottle_01
  seed: 836
- action: move
  at: after_exploration
  object: book_01
  seed: 820
- action: move
  at: after_exploration
  object: backpack_01
  seed: 114
- action: move
  at: before_query
  query: 6
  object: teddy_bear_01
  seed: 659
- action: move
  at: during_query
  query: 8
  after_s: 5.0
  object: power_drill_01
  seed: 806
