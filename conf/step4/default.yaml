# Step 4: elastic deformation through per-face Jacobians (paper Sec. 3.4).
# Stiffness unit: E in kPa-like "MeshOn units"; the paper clamps E at 1000 (min_young).
defaults:
  - schema   # the dataclass this group maps onto (flows/config.py): types, choices, no unknown keys
  - _self_

iterations: 1500             # cap on the iterations (it stops earlier when converged: Newton needs ~130 on the felt hat and the leather band)
convergence_tol: 2.0e-6      # converged: the loss fell by less than this fraction over convergence_window iterations (1e-5 stops the felt hat ~0.1% of the base diagonal short)
convergence_window: 10
solver: auto                 # the step's direction: newton (IPC's projected Newton in the vertices, meshon/deform/newton.py)
                             # | lbfgs (L-BFGS in J: crawls where a stiff shell meets a weak pull)
                             # | auto: newton for E <= newton_max_young and <= newton_max_vertices, else lbfgs (Step 4 barely moves plastics and
                             # metals, and Newton's linearized rigid turns of a stiff part sweep it through its own
                             # near-touching parts: glasses' hinges 1e-9 apart, which CCD then resolves at great cost)
newton_max_young: 1.0e+6     # auto: the stiffest material Newton takes (wood; fabrics, felts, leather, rubber, paper below)
newton_max_vertices: 4000    # auto: the largest welded accessory Newton takes (SuperLU's factorization of its Hessian:
                             # 0.2 s at 1903 vertices, 5-12 s at 8646 on 2 cores; L-BFGS above)
newton_damping: 1.0e-10      # newton: this times the mean diagonal of the elastic Hessian is added to its diagonal (1e-6 slows the band 40x)
memory: 10                   # L-BFGS pairs kept (solver=lbfgs)
step_size: 0.005             # a first step (no curvature known yet) moves no vertex farther than this, region units
trust_radius: 0.01           # no step proposes to move a vertex farther than this, region units (about h): CCD then sweeps
                             # only nearby primitives (a whole proposal can sweep a band through itself), and the
                             # step bound cuts little of it
armijo: 1.0e-4               # sufficient decrease of the line search (c1)
settle_iterations: 50        # then: the base barrier's stiffness decays geometrically so contacts close in (as Step 3)
settle_stiffness: 1.0e-3     # overall decay factor of kappa (and of the near-contact barrier's stiffness) in the settle phase
proximity_threshold: 0.1     # l, region units (paper: 0.01 in its unstated unit; 0.01 region units masks out almost every gap left by Step 3)
barrier_h: 0.01              # h (paper: 0.01), region units
proximity_weight: 1.0        # w_p
barrier_weight: 1.0          # kappa of the IPC barrier
contact_h: 1.0e-3            # a near-contact barrier: the same log barrier with this activation distance (above min_separation), region
                             # units, stiffened as in IPC (Li et al. 2020) by doubling after every step that brings the closest
                             # accessory-base pair nearer while it is within contact_h. It does nothing beyond contact_h (the fit
                             # is the paper's), but contacts settle where steps can slide along them instead of crawling toward
                             # min_separation, each step cut short by CCD (1000 iterations, 4-8 minutes, for the felt hat straight
                             # from Step 2); its stiffness starts at barrier_weight (barrier_h / contact_h)^2 (the main barrier's
                             # near-contact strength); 0 = none. Its reach is at most the start's closest contact (above the
                             # offset): it never pushes the start (a stiff ring Step 3 left closer crawled away for 1550 iterations)
contact_max_stiffness: 1.0e+4  # ... and doubles up to this times its start
elastic_weight: 3.0e-4       # lambda_e on the neo-Hookean energy (area-weighted, region units^2) and the bending energy
thickness: 0.02              # shell thickness t of the bending energy E t^2/(24(1-nu^2)) sum (dtheta)^2 3|e|^2/A, region units; 0 = membrane only (not in the paper: without it soft shells crumple)
rebuild_every: 20            # accessory distance structure rebuilt every 20 iterations (paper)
ipc_margin: ${mul:1.5,${.barrier_h}}   # 1.5 h: base faces this close to the accessory enter the collision mesh, region units (> barrier_h)
min_separation: 1.0e-5       # accepted steps keep the accessory this far from the base, region units
ccd: true                    # continuous collision checks of every step; false = the end shape's crossing test only (an ablation)
ccd_tolerance: 1.0e-3        # Tight-Inclusion's time tolerance: the bound is conservative, at most 0.1% of the step short
ipc_threads: 1               # ipctk threads: 1 = bit-for-bit reproducible (its parallel sums vary run to run); 0 = all cores
                             # (ipctk's 1e-6 takes seconds when faces approach parallel, as a fitting shell's do)
ipc_check_threads: 0         # ipctk threads for the answers no thread order changes (crossing tests, empty contact sets, free steps,
                             # smallest distances; a set or step that is not is computed again on ipc_threads, so results stay
                             # the same to the bit): 0 = all cores (meshon/contact/threads.py)
ccd_fraction: 0.8            # a step is cut to this fraction of ipctk's collision-free step size
max_backtracks: 8            # halvings of a step whose end fails the exact intersection test or the line search
self_contact: true           # the accessory's own pairs in the barrier and the CCD, so a soft shell cannot fold into itself
                             # (an input that already crosses itself keeps those crossings: 2 rings around each are left out)
self_ccd: additive           # narrow phase of the own pairs' CCD: additive (ipctk's Additive CCD, stops at 0.9 of a contact; ~5x faster on a
                             # shell's near-parallel neighbours) | tight_inclusion (ccd_tolerance; the base's CCD always uses it)
self_clearance: 0.25         # own contact sets reach this many self-contact h beyond the barrier's reach: at the shapes near
                             # one (within half the spare distance, up to a rigid motion) no own pair can be within reach, so
                             # the barrier, the CCD and the crossing test need no broad phase (0: the barrier's set is built at
                             # every new shape; its bound still spares CCD and crossing tests). Step-4 benchmark, 500 + 50
                             # iterations, one run each: 0 -> 79.8 s, 0.25 -> 78.1, 0.5 -> 78.9, 1.0 -> 82.1 (a wider set costs more to build)
area_floor: 1.0e-12          # faces below this fraction of the mean area are zero-area: weight 0 in the Poisson solve, regularized in E_NH (no NaN)
min_young: 1000.0            # E is clamped at this (paper: E >= 1000)
default_material: plastic    # used when example.yaml gives no material
unknown_material: error      # a material text matching no entry below: error (listing them) | default (default_material, recorded)
# Offline material table: example.yaml text is matched against these names (longest whole word wins).
# E in MeshOn units (~kPa), nu Poisson's ratio. Fabric/leather values are effective membrane moduli.
materials:
  wool: {E: 1.0e+3, nu: 0.3}
  knit: {E: 1.0e+3, nu: 0.3}
  cotton: {E: 2.0e+3, nu: 0.3}
  fabric: {E: 2.0e+3, nu: 0.3}
  cloth: {E: 2.0e+3, nu: 0.3}
  silicone: {E: 2.0e+3, nu: 0.45}
  rubber: {E: 5.0e+3, nu: 0.45}
  elastic: {E: 2.0e+3, nu: 0.4}
  felt: {E: 1.0e+4, nu: 0.3}
  soft felt: {E: 5.0e+3, nu: 0.3}
  stiff felt: {E: 3.0e+4, nu: 0.3}
  leather: {E: 5.0e+4, nu: 0.4}
  foam: {E: 1.0e+3, nu: 0.2}
  straw: {E: 1.0e+5, nu: 0.3}
  paper: {E: 2.0e+5, nu: 0.3}
  wood: {E: 1.0e+6, nu: 0.35}
  plastic: {E: 2.0e+6, nu: 0.4}
  acrylic: {E: 3.0e+6, nu: 0.37}
  glass: {E: 7.0e+7, nu: 0.22}
  metal: {E: 1.0e+8, nu: 0.3}
  aluminium: {E: 7.0e+7, nu: 0.33}
  silver: {E: 8.3e+7, nu: 0.37}
  gold: {E: 7.9e+7, nu: 0.42}
  titanium: {E: 1.1e+8, nu: 0.32}
  steel: {E: 2.0e+8, nu: 0.3}
# Diffusion guidance (paper Sec. 3.4, following MeshUp): Score Distillation Sampling through a diffusers model
sds:
  enabled: auto              # auto: on when the model below loads from local files (else logged, and Step 4 runs without)
                             # | true: required (a missing model stops the run before Init) | false: never loaded
  model: DeepFloyd/IF-I-XL-v1.0   # hub id (read from the local Hugging Face cache only) or a save_pretrained folder;
                             # pixel models (DeepFloyd IF stage I, 64 px: MeshUp's) and latent ones (Stable Diffusion 1.x/2.x)
  variant: null              # weight variant to load, e.g. fp16 (null: the default weights)
  weight: 1.0e-3             # lambda_SDS (the paper gives no value; uncalibrated here without model weights)
  guidance_scale: 100.0      # classifier-free guidance s (MeshUp: 100)
  t_min: 0.02                # t ~ U[t_min, t_max] of the training steps (MeshUp: 0.02 .. 0.98)
  t_max: 0.98
  trust_radius: 0.01         # while guided, no Step-4 iteration moves a vertex farther (region units): the sample's
                             # linear model holds near where it was drawn
  weighting: sds             # w(t) = 1 - alphabar_t (sds) | 1 (uniform)
  prompt: "{base} wearing {accessory}"   # from example.yaml's texts
  negative_prompt: ""
  views: 4                   # random views per SDS sample, one batch through the model (MeshUp: 8)
  render_size: 256           # pixels of each view, resized (anti-aliased) to the model's input size
  azimuth: [0.0, 360.0]      # degrees around `up`, 0 = looking at the base's front
  elevation: [-10.0, 60.0]   # degrees above the horizon (MeshUp: up to 60)
  fov: [30.0, 60.0]          # vertical field of view, degrees
  margin: 1.1                # the sphere around the accessory and the region / half the view height
  up: [0.0, 1.0, 0.0]        # the base file's up axis
  front: [0.0, 0.0, 1.0]     # the direction the base faces
  base_margin: 3.0           # base faces within 3 framing radii are rendered around the accessory
  albedo: [0.7, 0.7]         # grey of (accessory, base)
  ambient: 0.25
  background: 1.0
  device: ${device}          # where the model runs: auto (cuda when available) | cpu | cuda | cuda:<n>; the run's device
  half_precision: true       # float16 model on CUDA (float32 on the CPU)
  seed: 0
