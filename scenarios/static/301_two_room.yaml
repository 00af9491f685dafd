name: static-301-two_room
world:
  seed: 301
  template: two_room
queries:
- kind: name
  target:
    category: apple
  text: apple
- kind: name
  target:
    category: cereal box
  text: cereal box
- kind: synonym
  target:
    category: teddy bear
  text: plush toy
- kind: colour
  target:
    object: spatula_01
  text: the black spatula
- kind: description
  target:
    category: rubber duck
  text: a bath toy
- kind: image
  target:
    category: table lamp
  image:
    category: table lamp
    variant: white-shade
    seed: 89
- kind: name
  target:
    category: backpack
  text: backpack
- kind: colour
  target:
    object: laptop_01
  text: the black laptop
- kind: synonym
  target:
    category: mug
  text: tea mug
- kind: image
  target:
    category: towel
  image:
    category: towel
    variant: blue
    seed: 861
