# MeshOn composition: every hyperparameter lives in this tree (defaults = the paper's values).
# Lengths are in region units: 1 = the diagonal of the highlighted region's bounding box.
defaults:
  - init: default
  - step1: default
  - step2: default
  - step3: default
  - step4: default
  - _self_

example: null            # name of a built-in example in data/examples/
example_dir: null        # ... or any folder in the example format (example.yaml)
output_dir: null         # null: Hydra's run dir (outputs/<date>/<time>, or the sweep job dir)
store_dir: ${oc.env:MESHON_STORE,.meshon_store}   # stage artifacts and Prefect cache records
progress: true           # progress bars
region:                  # how the problem reads the highlighted region (meshon/problem.py)
  band_ratio: 0.3        # normals' covariance eigenvalues min/mid below this: the region wraps an axis...
  min_mean_normal: 0.3   # ...and, when the mean normal is also below this, Step 2 approaches along that axis
  points_per_accessory_vertex: 1.0   # the region side of L_p: this many points per accessory vertex, within max_samples; a coarser region gets area-uniform samples (0 = its vertices only, the paper)
  max_samples: 2000      # ... adding at most this many samples (their cost grows with every Step 1-4 iteration)
  sample_seed: 0         # seed of those area-uniform region samples

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}
    subdir: ${hydra.job.num}
  job_logging:
    loggers:
      httpx: {level: WARNING}
      httpcore: {level: WARNING}
