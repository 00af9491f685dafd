name: static-304-two_room
world:
  seed: 304
  template: two_room
queries:
- kind: name
  target:
    category: book
  text: book
- kind: name
  target:
    category: vase
  text: vase
- kind: synonym
  target:
    category: teddy bear
  text: plush toy
- kind: colour
  target:
    object: remote_control_01
  text: the grey remote control
- kind: description
  target:
    category: frying pan
  text: a pan for cooking
- kind: image
  target:
    category: laundry basket
  image:
    category: laundry basket
    variant: brown
    seed: 164
- kind: name
  target:
    category: soccer ball
  text: soccer ball
- kind: colour
  target:
    object: plate_01
  text: the white plate
- kind: synonym
  target:
    category: pitcher
  text: jug
- kind: image
  target:
    category: bottle
  image:
    category: bottle
    variant: white
    seed: 136
