name: static-104-two_room
world:
  seed: 104
  template: two_room
queries:
- kind: name
  target:
    category: orange
  text: orange
- kind: name
  target:
    category: apple
  text: apple
- kind: synonym
  target:
    category: keyboard
  text: computer keyboard
- kind: colour
  target:
    object: pitcher_01
  text: the blue pitcher
- kind: description
  target:
    category: rubiks cube
  text: a colourful puzzle toy
- kind: image
  target:
    category: tissue box
  image:
    category: tissue box
    variant: white
    seed: 941
- kind: name
  target:
    category: laundry basket
  text: laundry basket
- kind: colour
  target:
    object: book_01
  text: the red book
- kind: synonym
  target:
    category: bottle
  text: water bottle
- kind: image
  target:
    category: vase
  image:
    category: vase
    variant: blue-tall
    seed: 366
