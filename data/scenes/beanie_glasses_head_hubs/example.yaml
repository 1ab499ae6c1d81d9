# A scene: two accessories fitted in order on one head; the glasses are fitted on the head wearing the beanie.
base:
  mesh: ../../meshes/base_head_hubs.obj
  text: a stylised bald head
accessories:
  - mesh: ../../meshes/acc_hat_beanie_hubs.obj
    text: a knitted beanie
    material: wool
    region: {sphere: {center: [0.0, 0.86, 0.0], radius: 0.25}}   # the top of the head, base file units
  - mesh: ../../meshes/acc_glasses_aviators_hubs.obj
    text: aviator glasses
    material: metal
    region: glasses_region.txt
