name: tuning-402-studio
world:
  seed: 402
  template: studio
queries:
- kind: name
  target:
    category: book
  text: book
- kind: name
  target:
    category: scissors
  text: scissors
- kind: synonym
  target:
    category: banana
  text: bananas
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
    category: sponge
  image:
    category: sponge
    variant: yellow
    seed: 585
- kind: name
  target:
    category: tissue box
  text: tissue box
- kind: colour
  target:
    object: keyboard_01
  text: the black keyboard
- kind: synonym
  target:
    category: bottle
  text: drink bottle
- kind: image
  target:
    category: rubber duck
  image:
    category: rubber duck
    variant: yellow
    seed: 822
events:
- action: move
  at: after_exploration
  object: rubber_duck_01
  seed: 116
- action: move
  at: after_exploration
  object: sponge_01
  seed: 755
- action: move
  at: after_exploration
  object: banana_01
  seed: 180
- action: move
  at: before_query
  query: 6
  object: tissue_box_01
  seed: 849
- action: move
  at: during_query
  query: 8
  after_s: 5.0
  object: bottle_01
  seed: 653
