name: static-105-studio
world:
  seed: 105
  template: studio
queries:
- kind: name
  target:
    category: mug
  text: mug
- kind: name
  target:
    category: sponge
  text: sponge
- kind: synonym
  target:
    category: remote control
  text: tv remote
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
    object: shoe_01
  text: the black shoe
- kind: synonym
  target:
    category: banana
  text: bananas
- kind: image
  target:
    category: orange
  image:
    category: orange
    variant: orange
    seed: 982
