# Parameters of the DVC pipeline (dvc.yaml). `dvc repro` re-runs a stage when a value
# it lists changes; `dvc exp run -S replication.quick=true` tries the quick mode.
replication:
  # quick mode: the engine's short horizons and few epochs (smoke test, not the replication)
  quick: false
  # seeds of the paper, holdout, realistic and MIMO grids (mean ± std over these)
  seeds: [0, 1, 2]
  # seeds of the data-size and noise ablations
  ablation_seeds: [0]
  # the engine's experiments (conf/experiment/<name>.yaml) the sweep runs
  experiments: [paper, holdout, realistic, data_size, noise, regime, mimo, mismatch_param, mismatch_mechanism]
  # joblib workers of the sweep (does not change results)
  n_jobs: 2
  # store the per-job figure artifact (figures/true_vs_predicted.png) of every run
  run_figures: false
  # the pipeline's MLflow store (sqlite + artifacts), relative to the repository root
  store: results/replication
