# Run and sweep directories, progress and tracking callbacks.
# Launchers are Hydra's own: hydra/launcher=basic (default, sequential),
# hydra/launcher=joblib hydra.launcher.n_jobs=2 (the cores of one machine),
# hydra/launcher=submitit_local (local processes) and hydra/launcher=submitit_slurm
# (a SLURM cluster; see conf/hydra/launcher/slurm.yaml for our defaults).
run:
  dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S}
sweep:
  dir: ${paths.log_dir}/${task_name}/multirun/${now:%Y-%m-%d_%H-%M-%S}
  subdir: ${hydra.job.num}
job:
  chdir: false
callbacks:
  # migrate the tracking store and check every job's config before the sweep starts
  prepare:
    _target_: nlsysid.callbacks.PrepareSweep
  # "job k of n started/done, elapsed, estimate left" during sweeps
  progress:
    _target_: nlsysid.callbacks.Progress
help:
  app_name: nlsysid-run
  header: |-
    nlsysid-run: one identification job (simulate -> Δ0 -> split -> fit -> simulate ->
    metrics -> MLflow run), or a sweep with -m. Finished jobs are skipped on re-runs.
  footer: |-
    Examples:
      nlsysid-run plant=three_tank excitation=step method=nl2sq
      nlsysid-run -m experiment=paper seed=0,1,2
      nlsysid-run -m experiment=paper hydra/launcher=joblib hydra.launcher.n_jobs=2
      nlsysid-run quick=true tracking=none
    Browse runs: mlflow ui --backend-store-uri sqlite:///logs/mlflow.db
    Powered by Hydra (https://hydra.cc); use --hydra-help to view Hydra specific help.
