# Step 2: trajectory-based intersection solve (paper Sec. 3.2).
defaults:
  - schema   # the dataclass this group maps onto (flows/config.py): types, choices, no unknown keys
  - _self_

n_candidates: 100          # n intersection-free start poses (paper: 100)
timesteps: 25              # m SLERP timesteps per trajectory (paper: 25)
sigma_rotation: 0.1        # initial sigma_rot, radians
sigma_perpendicular: 0.1   # sigma_perp, region units
mu_parallel: 0.5           # mu_par along the mean region normal, region units
sigma_parallel: 0.25       # initial sigma_par, region units
scale_min: 1.0             # s ~ U(s_min, s_max) x Step-1 scale
scale_max: 1.5
widen_factor: 1.5          # sigma_rot, sigma_par *= widen_factor after each round
samples_per_round: 100
max_rounds: 30
proximity_threshold: 0.5   # l of L_p ranking the timesteps, region units
loss_points: 2048          # vertices per side of L_p for the best-screened timesteps; null = all
screen_points: 256         # vertices per side of the first ranking of all n x m timesteps
screen_keep: 200           # timesteps re-scored with loss_points
alternative_targets: 2     # Step 1's other minima (lowest L_p first) that also get n trajectories; 0 = R1 only (the paper)
free_per_target: 2         # free poses per target handed to Step 3: the tightest free timestep, then the next on other
                           # trajectories lying apart (the tightest free timestep is a poor guide to where Step 3 ends
                           # when the Step-1 pose sinks deep into the base); 1 = one (the paper)
free_distinct: 0.05        # "apart": RMS surface distance, x posed accessory diagonal
criterion: exact           # exact (edge crossings + winding numbers) | barrier (the paper's L_IPC > 0)
barrier_h: 0.01            # h of the barrier criterion, region units
seed: 0
