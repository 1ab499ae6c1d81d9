# Step 1: rigid tight fit with intersections (paper Sec. 3.1).
defaults:
  - schema   # the dataclass this group maps onto (flows/config.py): types, choices, no unknown keys
  - _self_

iterations: 200
lr_rotation: 0.02         # Adam, on the 6D rotation entries
lr_translation: 0.01      # Adam, region units
lr_scale: 0.01            # Adam, on log(scale)
proximity_threshold: 0.5  # l (paper: 0.5), region units
max_points: null          # vertices per side in L_p; null = all (the paper)
restart_angle: 0.26       # radians (15 deg): restarts turn R1 by +-this about each principal axis of the accessory; 0 = none (the paper)
restart_iterations: 50    # Step-1 iterations per restart (6 restarts)
restart_points: 1000      # vertices per side in a restart's L_p; null = all
restart_distinct: 0.02    # a restart is a new minimum beyond this RMS surface distance, x posed accessory diagonal
seed: 0
