base:
  mesh: ../../meshes/base_head_hubs.obj
  text: a stylised bald head
accessory:
  mesh: ../../meshes/acc_glasses_aviators_hubs.obj
  text: aviator glasses
  material: metal
region: region.txt
