name: tuning-401-two_room
world:
  seed: 401
  template: two_room
queries:
- kind: name
  target:
    category: lemon
  text: lemon
- kind: name
  target:
    category: vase
  text: vase
- kind: synonym
  target:
    category: cushion
  text: pillow
- kind: colour
  target:
    object: mug_02
  text: the white mug
- kind: description
  target:
    category: bowl
  text: a round container for soup or cereal
- kind: image
  target:
    category: teddy bear
  image:
    category: teddy bear
    variant: brown
    seed: 900
- kind: name
  target:
    category: bottle
  text: bottle
- kind: colour
  target:
    object: laptop_01
  text: the black laptop
- kind: synonym
  target:
    category: tissue box
  text: kleenex
- kind: image
  target:
    category: tennis ball
  image:
    category: tennis ball
    variant: green
    seed: 992
events:
- action: move
  at: after_exploration
  object: bowl_01
  seed: 904
- action: move
  at: after_exploration
  object: cushion_01
  seed: 304
- action: move
  at: after_exploration
  object: vase_01
  seed: 840
- action: move
  at: before_query
  query: 6
  object: bottle_01
  seed: 169
- action: move
  at: during_query
  query: 8
  after_s: 5.0
  object: tissue_box_01
  seed: 995
