# Initialization R0 (paper Sec. 3.5, supplementary "VLM"); orientation by an offline geometric search.
defaults:
  - schema   # the dataclass this group maps onto (flows/config.py): types, choices, no unknown keys
  - _self_

scale_factor: 2.0              # s* = scale_factor * diag(region bbox) / diag(accessory bbox)  (paper: 2.0)
translation_jitter: 0.0        # std of the Gaussian jitter eta on t* = region centroid, region units (paper: optional)
orientation: search            # search | input (keep the accessory file's orientation)
random_candidates: 0           # random rotations tried besides the 24 axis-aligned ones
include_input_placement: true  # also try the pose the accessory has in its file when it sits near the region
search_iterations: 20          # short Step-1 fit per candidate
search_points: 500             # vertices per side in those fits
search_lr_rotation: 0.05
search_lr_translation: 0.02
search_lr_scale: 0.02
proximity_threshold: 0.5       # l of the search fits, region units
keep_input_margin: 0.2         # another orientation must score >20% better than the input's to replace it
seed: 0
