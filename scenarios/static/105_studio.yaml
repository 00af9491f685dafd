name: static-105-studio
world:
  seed: 105
  template: studio
queries:
- kind: name
  target:
    category: orange
  text: orange
- kind: name
  target:
    category: spray bottle
  text: spray bottle
- kind: synonym
  target:
    category: rubber duck
  text: duck
- kind: colour
  target:
    object: cushion_01
  text: the blue cushion
- kind: description
  target:
    category: keyboard
  text: a keyboard for typing
- kind: image
  target:
    category: toy airplane
  image:
    category: toy airplane
    variant: blue
    seed: 169
- kind: name
  target:
    category: alarm clock
  text: alarm clock
- kind: colour
  target:
    object: soccer_ball_01
  text: the white soccer ball
- kind: synonym
  target:
    category: banana
  text: bananas
- kind: image
  target:
    category: pitcher
  image:
    category: pitcher
    variant: blue
    seed: 982
