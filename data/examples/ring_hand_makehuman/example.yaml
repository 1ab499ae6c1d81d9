base:
  mesh: ../../meshes/base_hand_makehuman_right.obj
  text: a right hand
accessory:
  mesh: ../../meshes/acc_ring_band_massey.obj
  text: a plain ring
  material: gold
region: region.txt
