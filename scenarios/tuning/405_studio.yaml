name: tuning-405-studio
world:
  seed: 405
  template: studio
queries:
- kind: name
  target:
    category: book
  text: book
- kind: name
  target:
    category: teddy bear
  text: teddy bear
- kind: synonym
  target:
    category: rubiks cube
  text: puzzle cube
- kind: colour
  target:
    object: shoe_01
  text: the red shoe
- kind: description
  target:
    category: bottle
  text: a container for a drink
- kind: image
  target:
    category: plate
  image:
    category: plate
    variant: white
    seed: 708
- kind: name
  target:
    category: cushion
  text: cushion
- kind: colour
  target:
    object: power_drill_01
  text: the yellow power drill
- kind: synonym
  target:
    category: alarm clock
  text: clock
- kind: image
  target:
    category: scissors
  image:
    category: scissors
    variant: orange
    seed: 415
events:
- action: move
  at: after_exploration
  object: book_01
  seed: 20
- action: move
  at: after_exploration
  object: bottle_01
  seed: 431
- action: move
  at: after_exploration
  object: shoe_01
  seed: 448
- action: move
  at: before_query
  query: 6
  object: cushion_01
  seed: 392
- action: move
  at: during_query
  query: 8
  after_s: 5.0
  object: alarm_clock_01
  seed: 311
