base:
  mesh: base.obj
  text: a finger
accessory:
  mesh: accessory.obj
  text: a ring
  material: steel
region: region.txt
