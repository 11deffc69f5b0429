# SLURM through Hydra's submitit launcher with our defaults; set the partition etc. on
# the command line: hydra/launcher=slurm hydra.launcher.partition=cpu
# Log to a shared MLflow server (tracking=server tracking.tracking_uri=http://host:5000):
# a SQLite file on a network file system is not safe for concurrent writers.
defaults:
  - submitit_slurm
timeout_min: 60
cpus_per_task: 1
mem_gb: 4
tasks_per_node: 1
array_parallelism: 64
