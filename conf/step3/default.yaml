# Step 3: rigid finetuning with the IPC barrier (paper Sec. 3.3).
defaults:
  - schema   # the dataclass this group maps onto (flows/config.py): types, choices, no unknown keys
  - _self_

optimizer: adam              # adam: the paper's (lr_* below) | newton: Gauss-Newton in the 7 pose parameters, line-searched under
                             # the same checks (meshon/rigid/pose_newton.py): 2.5x faster and tighter (lower L_p), but converged the
                             # paper's loss tilts the low-poly top hat off its region (docs/benchmarks/README.md), so not yet the default
iterations: 300              # adam: its steps | newton: cap of the descent at the first kappa (it stops earlier when converged)
lr_rotation: 0.005           # adam
lr_translation: 0.002        # adam, region units
lr_scale: 0.002              # adam, on log(scale)
convergence_tol: 1.0e-5      # newton: a descent ends when an accepted step lowers L by less than this fraction
trust_radius: 0.02           # newton: no step moves a vertex farther, region units (the collision margin, 2 h: CCD stays local)
trust_turn: 0.1              # newton: nor turns by more radians, nor changes log(scale) by more (a small accessory's lever is short)
newton_damping: 1.0e-9       # newton: this times the mean diagonal of the Hessian is added to it (motions nothing resists)
ccd_fraction: 0.8            # newton: a step's first try is this fraction of ipctk's collision-free step size
proximity_threshold: 0.5     # l (paper: 0.5), region units
barrier_h: 0.01              # h (paper: 0.01), region units
proximity_weight: 1.0        # paper: L = L_p + L_IPC
barrier_weight: 1.0          # initial barrier stiffness kappa
barrier: ipc                 # ipc: full IPC barrier (vertex-face both ways + edge-edge, ipctk) | paper: b_h(d) on accessory vertices
ipc_margin: ${mul:2.0,${.barrier_h}}   # 2 h: base faces this close to the accessory enter the collision mesh (barrier, ccd), region units
barrier_sides: both          # accessory (paper: accessory vertices vs base) | both (+ base vertices vs accessory)
barrier_edge_spacing: 0.005  # extra barrier points along accessory edges, region units; 0 = vertices only (paper)
barrier_max_edge_points: 50000
adaptive_stiffness: true     # IPC's initial kappa: one contact at balance_distance*h balances the proximity pull
balance_distance: 0.5
settle_iterations: 50        # then: kappa decays geometrically so contacts close in; the tightest accepted pose wins (0: none)
settle_phases: 10            # newton: kappa falls in this many steps, each a descent of up to settle_iterations / settle_phases
settle_stiffness: 1.0e-5     # overall decay factor of kappa in the settle phase
stiffness_growth: 2.0        # IPC adaptive stiffness: kappa *= 2 after a blocked step; 1 = fixed
max_stiffness: 1.0e+6        # cap of kappa
min_separation: 1.0e-4       # accepted steps keep the accessory this far from the base (along the step with ccd), region units
ccd: true                    # continuous collision check of every step (ipctk); false = the end pose's crossings only (an ablation)
ccd_tolerance: 1.0e-6        # Tight-Inclusion's time tolerance (ipctk's default; bounds stay conservative)
ipc_threads: 1               # ipctk threads: 1 = the same inputs give the same bits (its parallel sums vary in the
                             # last digits run to run; on 2 cores 1 thread is no slower here); 0 = all cores
ipc_check_threads: 0         # ipctk threads for the answers no thread order changes (free steps, smallest distances; a step
                             # cut short is computed again on ipc_threads: the same bits): 0 = all cores (meshon/contact/threads.py)
max_backtracks: 8            # step halvings before a step is skipped
max_points: null             # vertices per side in L_p; null = all
alternative_starts: 5        # Step 2's other free poses (other Step-1 minima, other trajectories) Step 3 also runs from; 0 = the paper
screen_iterations: 0         # 0: every start runs in full (Adam's early progress does not predict its end: a snorkel mask's
                             # start ranked 5th of 6 after 60 + 10 iterations ends tightest, on the face; the others off it)
                             # | > 0: each start first runs this many iterations (+ screen_settle_iterations of settle),
screen_settle_iterations: 10 # and only the screen_keep starts whose screens end tightest (lowest L_p) then run in full
screen_keep: 2               # (cheaper where Step 2 hands on many starts; 60 / 10 / 2 was the default before 2026-12-24)
seed: 0
