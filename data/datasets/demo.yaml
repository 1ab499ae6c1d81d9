# The built-in examples (data/examples/). Entries: a built-in name, or a folder in the example
# format (relative paths are relative to this file).
description: every built-in example (4 real-mesh pairings, 2 procedural)
examples:
  - hat_head_makehuman
  - glasses_head_hubs
  - ring_hand_makehuman
  - band_arm_makehuman
  - torus_capsule
  - torus_capsule_tilted
