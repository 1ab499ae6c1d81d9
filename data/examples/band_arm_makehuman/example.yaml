base:
  mesh: ../../meshes/base_arm_makehuman_left.obj
  text: a left arm
accessory:
  mesh: ../../meshes/acc_ring_band_massey.obj
  text: a wide bracelet band
  material: leather
region: region.txt
