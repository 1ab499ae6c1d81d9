# MeshOn benchmark: every example of a dataset x every method, evaluated, tabulated, reported.
#   python -m flows.benchmark dataset=demo
#   python -m flows.benchmark --multirun step3.barrier_h=0.005,0.01   (one aggregated table: sweep_summary.md)
# Everything of conf/compose.yaml applies (init, step1..4, store_dir, progress, region).
defaults:
  - compose
  - baseline: default
  - evaluation: default
  - _self_

dataset: demo              # data/datasets/<name>.yaml
dataset_file: null         # ... or any dataset YAML file (takes precedence)
methods: [ours, init, step1, step2, step3, step4, best_icp, best_fgr, ransac_icp, ransac_fgr]
ablation: leave_one_out    # init..step4 rows: leave_one_out = the full pipeline without that stage (paper's
                           # ablation; "init" = the file's orientation instead of the orientation search) |
                           # cumulative = the pipeline stopped after that stage (no extra runs)
ablation_init:             # what replaces the initialization in the leave-one-out "init" row
  orientation: input
  include_input_placement: false
export: [ours, best_icp, best_fgr, ransac_icp, ransac_fgr]   # methods that get the full compose output folder
report: true               # report.html with renders and plots
task_runner:               # Prefect task runner of the flow
  name: processes          # processes | threads | dask
  max_workers: 2           # processes, threads: concurrent tasks (stages of different examples); 1 = one at a time
  threads_per_worker: 1    # processes: native threads (OpenMP, BLAS, torch until a stage sets torch_threads) of each worker process; 0 = the libraries' own
  address: null            # dask: scheduler address (null: a local cluster of `n_workers`)
  n_workers: 2

hydra:
  run:
    dir: outputs/benchmark/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}
  sweep:
    dir: multirun/benchmark/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}
    subdir: ${hydra.job.num}
