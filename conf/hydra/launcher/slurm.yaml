# SLURM through Hydra's submitit launcher (pip install -e '.[slurm]'), one job per sweep point:
#   python -m flows.benchmark --multirun hydra/launcher=slurm hydra.launcher.partition=gpu step3.barrier_h=0.005,0.01
# Point the jobs at one long-lived Prefect server (`prefect server start`; export PREFECT_API_URL=...)
# and a store_dir on a shared filesystem, so they share the cache.
defaults:
  - submitit_slurm

timeout_min: 240
cpus_per_task: 8
gpus_per_node: 0
mem_gb: 32
nodes: 1
tasks_per_node: 1
partition: null
array_parallelism: 16
setup: []                  # shell lines run before each job, e.g. ["source .venv/bin/activate"]
