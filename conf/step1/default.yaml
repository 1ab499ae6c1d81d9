# Step 1: rigid tight fit with intersections (paper Sec. 3.1).
iterations: 200
lr_rotation: 0.02         # Adam, on the 6D rotation entries
lr_translation: 0.01      # Adam, region units
lr_scale: 0.01            # Adam, on log(scale)
proximity_threshold: 0.5  # l (paper: 0.5), region units
max_points: null          # vertices per side in L_p; null = all (the paper)
seed: 0
