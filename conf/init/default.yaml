# Initialization R0 (paper Sec. 3.5, supplementary "VLM"); orientation by an offline geometric search.
defaults:
  - schema   # the dataclass this group maps onto (flows/config.py): types, choices, no unknown keys
  - _self_

scale_factor: 2.0              # s* = scale_factor * diag(region bbox) / diag(accessory bbox)  (paper: 2.0)
translation_jitter: 0.0        # std of the Gaussian jitter eta on t* = region centroid, region units (paper: optional)
orientation: search            # search (offline) | vlm (the paper's VLM agents, `vlm=<backend>`) | input (the file's orientation)
random_candidates: 0           # random rotations tried besides the 24 axis-aligned ones
include_input_placement: true  # also try the pose the accessory has in its file when it sits near the region
search_iterations: 20          # short Step-1 fit per candidate
search_points: 500             # vertices per side in those fits
search_lr_rotation: 0.05
search_lr_translation: 0.02
search_lr_scale: 0.02
proximity_threshold: 0.5       # l of the search fits, region units
keep_input_margin: 0.2         # another orientation must score >20% better than the input's to replace it
follow_candidates: 3           # unless the file's placement is kept: the next-best distinct candidates that Steps 1-3
                               # also follow (Step 1 fits each, Steps 2 and 3 follow its minima); the tightest Step-3
                               # end wins, so a short fit's score alone does not decide (0 = one candidate, the paper)
candidate_distinct: 0.02       # a candidate is another one if its short fit ends this far (RMS surface distance,
                               # x posed accessory diagonal) from every one kept
seed: 0
# orientation=vlm: the paper's multi-agent loop (supplementary "VLM"); which model answers is the `vlm` group
semantic:
  candidates: 20               # N candidate orientations of the accessory (paper: 20)
  include_input_orientation: true   # candidate 0 = the file's orientation (then 19 random ones)
  base_rotations: 8            # azimuths of the base tried for its most self-consistent labels (45 degrees apart)
  render:                      # the views the agents see (view 0 faces `front`, the rest 90 degrees apart about `up`)
    width: 512
    height: 512
    views: 4                   # M (paper: 4; the 8 cyclic/flip hypotheses need 4)
    azimuth_offset: 0.0
    elevation: 10.0            # degrees above the horizon
    fov: 40.0
    margin: 1.1
    up: [0.0, 1.0, 0.0]        # the base file's up axis (the paper turns the base about the vertical only)
    front: [0.0, 0.0, 1.0]
    albedo: [0.7, 0.7]         # uniform grey (base, accessory)
    ambient: 0.25
    background: 1.0
    threads: 0
  face_weight: 0.5             # a view's match: 0.5 visible_face + 0.5 projected_up, each times both confidences
  sequence_penalty: 0.5        # minus 0.5 x the share of views that no rigid rotation's label sequence explains
  refine_samples: 20000        # then (not in the paper): the frames within refine_angle of the chosen one that explain
                               # the labels of ALL candidates best, averaged (the chosen candidate alone can be ~60 deg
                               # off; every view of every candidate constrains the pose); 0 = the paper's R* as chosen
  refine_angle: 60.0
  describer_images: true       # the Describer also sees 4 views of each mesh (paper: optional)
  material: true               # ask the Material Verifier (feeds Step 4 when example.yaml gives no material)
  composition_views: 128       # pixels per view of candidates.png (each candidate on the base); 0 = none
  material_anchors: ${step4.materials}   # the Verifier answers on the scale of the offline table
  min_young: ${step4.min_young}
  seed: 0
vlm: ${vlm}                    # the top-level `vlm` group (conf/vlm/<name>.yaml), chosen with vlm=<name>
