# Registration baselines (paper supplementary, "Comparison with Point Registration Methods"), Open3D.
# Lengths in region units (1 = diagonal of the highlighted region's bounding box), like every length in conf/.
defaults:
  - schema   # the dataclass this group maps onto (flows/config.py): types, choices, no unknown keys
  - _self_

initializations: 50          # random start rotations of Best ICP / Best FGR (paper: n = 50, best RMSE wins)
scale_factor: 2.0            # the heuristic initialization's s* (paper: 2.0); translation = region centroid
target: region               # region | base: points the accessory is registered to
icp_threshold: 5000.0        # ICP max correspondence distance (paper: th = 5000, "abnormally high" = all pairs)
icp_iterations: 30           # Open3D's default ICPConvergenceCriteria
icp_with_scaling: false      # the paper's ICP is rigid
voxel_size: 0.05             # FPFH / FGR / RANSAC downsampling voxel (paper: 0.05)
distance_multiplier: 1.5     # correspondence distance = 1.5 * voxel (paper: 1.5, Open3D's example value)
normal_radius: 2.0           # normals estimated within 2 voxels (Open3D's example)
feature_radius: 5.0          # FPFH within 5 voxels (Open3D's example)
max_nn_normal: 30
max_nn_feature: 100
fgr_iterations: 64           # Open3D's FastGlobalRegistrationOption defaults
fgr_decrease_mu: true
fgr_tuple_scale: 0.95
fgr_maximum_tuple_count: 1000
ransac_n: 3                  # Open3D's example RANSAC settings
ransac_edge_length: 0.9
ransac_max_iterations: 100000
ransac_confidence: 0.999
seed: 0
