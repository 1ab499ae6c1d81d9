base:
  mesh: ../../meshes/base_head_hubs.obj
  text: a stylised bald head
accessory:
  mesh: ../../meshes/acc_hat_beanie_hubs.obj
  text: a knitted beanie
  material: soft knitted wool
region: region.txt
