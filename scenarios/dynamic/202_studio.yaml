name: dynamic-202-studio
world:
  seed: 202
  template: studio
queries:
- kind: name
  target:
    category: teddy bear
  text: teddy bear
- kind: name
  target:
    category: rubber duck
  text: rubber duck
- kind: synonym
  target:
    category: alarm clock
  text: clock
- kind: colour
  target:
    object: toy_airplane_01
  text: the red toy airplane
- kind: description
  target:
    category: potted plant
  text: a plant growing in a pot
- kind: image
  target:
    category: cushion
  image:
    category: cushion
    variant: blue
    seed: 721
- kind: name
  target:
    category: pitcher
  text: pitcher
- kind: colour
  target:
    object: shoe_01
  text: the red shoe
- kind: synonym
  target:
    category: tennis ball
    also:
    - soccer ball
  text: ball
- kind: image
  target:
    category: laptop
  image:
    category: laptop
    variant: silver
    seed: 600
events:
- action: move
  at: after_exploration
  object: potted_plant_01
  seed: 699
- action: move
  at: after_exploration
  object: toy_airplane_01
  seed: 441
- action: move
  at: after_exploration
  object: teddy_bear_01
  seed: 736
- action: move
  at: before_query
  query: 6
  object: pitcher_01
  seed: 455
- action: move
  at: during_query
  query: 8
  after_s: 5.0
  object: tennis_ball_01
  seed: 757
