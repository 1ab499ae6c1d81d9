# How the problem reads the highlighted region (meshon/geometry/normalize.py; dataclass RegionConfig).
defaults:
  - schema   # the dataclass this group maps onto (flows/config.py): types, choices, no unknown keys
  - _self_

band_ratio: 0.3                   # normals' covariance eigenvalues min/mid below this: the region wraps an axis...
min_mean_normal: 0.3              # ...and, when the mean normal is also below this, Step 2 approaches along that axis
points_per_accessory_vertex: 1.0  # the region side of L_p: this many points per accessory vertex, within max_samples; a coarser region gets area-uniform samples (0 = its vertices only, the paper)
max_samples: 2000                 # ... adding at most this many samples (their cost grows with every Step 1-4 iteration)
sample_seed: 0                    # seed of those area-uniform region samples
