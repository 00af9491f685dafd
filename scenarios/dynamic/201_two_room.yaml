name: dynamic-201-two_room
world:
  seed: 201
  template: two_room
queries:
- kind: name
  target:
    category: can
  text: can
- kind: name
  target:
    category: spray bottle
  text: spray bottle
- kind: synonym
  target:
    category: sponge
  text: scrubber
- kind: colour
  target:
    object: bowl_01
  text: the green bowl
- kind: description
  target:
    category: mug
  text: something to drink coffee or tea from
- kind: image
  target:
    category: cushion
  image:
    category: cushion
    variant: blue
    seed: 984
- kind: name
  target:
    category: bottle
  text: bottle
- kind: colour
  target:
    object: teddy_bear_01
  text: the brown teddy bear
- kind: synonym
  target:
    category: book
  text: textbook
- kind: image
  target:
    category: scissors
  image:
    category: scissors
    variant: blue
    seed: 105
events:
- action: move
  at: after_exploration
  object: sponge_01
  seed: 798
- action: move
  at: after_exploration
  object: can_01
  seed: 401
- action: move
  at: after_exploration
  object: mug_01
  seed: 819
- action: move
  at: before_query
  query: 6
  object: bottle_01
  seed: 579
- action: move
  at: during_query
  query: 8
  after_s: 5.0
  object: book_01
  seed: 454
