base:
  mesh: ../../meshes/base_head_makehuman.obj
  text: a head of a man
accessory:
  mesh: ../../meshes/acc_hat_fedora_makehuman.obj
  text: a fedora hat
  material: stiff felt
region: region.txt
