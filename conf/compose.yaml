# MeshOn composition: every hyperparameter lives in this tree. Defaults are the paper's values
# where the paper gives one (each group's comments say where we differ, and why).
# Lengths are in region units: 1 = the diagonal of the highlighted region's bounding box.
defaults:
  - region: default
  - init: default
  - step1: default
  - step2: default
  - step3: default
  - step4: default
  - preview: default      # preview.png of the output (conf/preview)
  - bvh: default          # which BVH answers the closest-point queries: embree (CPU) | warp (CPU/CUDA) (conf/bvh)
  - rig: default          # scene.glb on a rigged glTF base: accessories bound to its skeleton (conf/rig)
  - vlm: gemini          # which VLM answers init.orientation=vlm (conf/vlm: gemini | openai | replay)
  - _self_

example: null            # name of a built-in example in data/examples/
example_dir: null        # ... or any folder in the example format (example.yaml)
output_dir: null         # null: Hydra's run dir (outputs/<date>/<time>, or the sweep job dir)
store_dir: ${oc.env:MESHON_STORE,.meshon_store}   # stage artifacts and Prefect cache records
progress: true           # progress bars
device: auto             # torch device of every stage's tensors, SDS and the semantic scores: auto (cuda when torch
                         # sees a GPU, else cpu, said in the log) | cpu | cuda | cuda:<n>; the Embree BVH, ipctk's
                         # barrier and CCD and the Poisson solve run on the CPU whatever it says
torch_threads: 1         # torch's intra-op CPU threads where a stage runs (0 = torch's default, one per core): its tensors are small and
                         # its spinning threads contend with FCPW's and ipctk's parallel queries (1 thread: Init-Step 3 0.8x the time on
                         # 2 cores, the same results; docs/benchmarks/README.md). Part of the stage keys, like device.
blas_threads: 1          # numpy's and scipy's BLAS threads where a stage runs (0 = left as they are; OpenBLAS's own default is one per
                         # core): its calls are small and its spinning threads contend with ipctk's, Embree's and FCPW's (1 thread: the
                         # Step-4 benchmark 61.1 s against 70.3-71.7 s on 2 cores, one run); a threaded BLAS splits its sums by thread
                         # count, so 1 also makes the results the same on any number of cores. Part of the stage keys, like torch_threads.
pipeline: [init, step1, step2, step3, step4]      # the stages, in order (config sections; tasks/<stage>.py);
                         # 'pipeline=[init,step1,step2,step3]' gives the rigid result

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}
    subdir: ${hydra.job.num}
  callbacks:
    aggregate:
      _target_: flows.sweep.AggregateSweep   # on --multirun: sweep_results.csv + sweep_summary.md in the sweep dir
  job_logging:
    loggers:
      httpx: {level: WARNING}
      httpcore: {level: WARNING}
