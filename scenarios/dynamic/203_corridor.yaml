name: dynamic-203-corridor
world:
  seed: 203
  template: corridor
queries:
- kind: name
  target:
    category: tissue box
  text: tissue box
- kind: name
  target:
    category: banana
  text: banana
- kind: synonym
  target:
    category: keyboard
  text: computer keyboard
- kind: colour
  target:
    object: shoe_01
  text: the red shoe
- kind: description
  target:
    category: spray bottle
  text: a bottle of cleaning liquid
- kind: image
  target:
    category: potted plant
  image:
    category: potted plant
    variant: orange-pot
    seed: 149
- kind: name
  target:
    category: plate
  text: plate
- kind: colour
  target:
    object: vase_01
  text: the blue vase
- kind: synonym
  target:
    category: cushion
  text: throw pillow
- kind: image
  target:
    category: scissors
  image:
    category: scissors
    variant: orange
    seed: 463
events:
- action: move
  at: after_exploration
  object: keyboard_01
  seed: 668
- action: move
  at: after_exploration
  object: spray_bottle_01
  seed: 815
- action: move
  at: after_exploration
  object: tissue_box_01
  seed: 101
- action: move
  at: before_query
  query: 6
  object: plate_01
  seed: 474
- action: move
  at: during_query
  query: 8
  after_s: 5.0
  object: cushion_01
  seed: 742
