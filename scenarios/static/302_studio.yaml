name: static-302-studio
world:
  seed: 302
  template: studio
queries:
- kind: name
  target:
    category: tennis ball
  text: tennis ball
- kind: name
  target:
    category: scissors
  text: scissors
- kind: synonym
  target:
    category: apple
  text: fruit
- kind: colour
  target:
    object: table_lamp_01
  text: the white table lamp
- kind: description
  target:
    category: tissue box
  text: a box of paper tissues
- kind: image
  target:
    category: keyboard
  image:
    category: keyboard
    variant: black
    seed: 296
- kind: name
  target:
    category: spray bottle
  text: spray bottle
- kind: colour
  target:
    object: alarm_clock_01
  text: the white alarm clock
- kind: synonym
  target:
    category: cushion
  text: pillow
- kind: image
  target:
    category: spatula
  image:
    category: spatula
    variant: black
    seed: 485
