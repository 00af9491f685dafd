name: tuning-404-two_room
world:
  seed: 404
  template: two_room
queries:
- kind: name
  target:
    category: tissue box
  text: tissue box
- kind: name
  target:
    category: apple
  text: apple
- kind: synonym
  target:
    category: lemon
    also:
    - orange
  text: citrus
- kind: colour
  target:
    object: backpack_01
  text: the red backpack
- kind: description
  target:
    category: orange
  text: a round orange citrus fruit
- kind: image
  target:
    category: mug
  image:
    category: mug
    variant: pybullet-white
    seed: 51
- kind: name
  target:
    category: toy airplane
  text: toy airplane
- kind: colour
  target:
    object: power_drill_01
  text: the yellow power drill
- kind: synonym
  target:
    category: rubiks cube
  text: cube puzzle
- kind: image
  target:
    category: alarm clock
  image:
    category: alarm clock
    variant: black
    seed: 424
events:
- action: move
  at: after_exploration
  object: tissue_box_01
  seed: 694
- action: move
  at: after_exploration
  object: power_drill_01
  seed: 742
- action: move
  at: after_exploration
  object: orange_01
  seed: 549
- action: move
  at: before_query
  query: 6
  object: toy_airplane_01
  seed: 908
- action: move
  at: during_query
  query: 8
  after_s: 5.0
  object: rubiks_cube_01
  seed: 631
