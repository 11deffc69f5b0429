# Primary config of `nlsysid-run`: with no arguments it runs one sensible job, the CSTR
# under a PRBS identified by kSINDYc under the paper protocol (seed 0), logged to the
# embedded SQLite MLflow store ${paths.log_dir}/mlflow.db.
#
#   nlsysid-run                                   # that job
#   nlsysid-run plant=three_tank method=nl2sq     # another cell
#   nlsysid-run -m experiment=paper seed=0,1,2    # the paper's grid, three seeds
#
# Groups mirror the benchmark's axes (design.md §8); `_self_` comes first so that group
# and experiment files override the defaults below.
defaults:
  - _self_
  - plant: cstr
  - excitation: prbs
  - method: ksindyc
  - protocol: paper
  - canm: default
  - noise: none
  - tracking: sqlite
  - paths: default
  - hydra: default
  - experiment: null
  - optional local: default
  # Hydra's basic sweeper plus whole-sweep validation and longest-jobs-first order
  - override hydra/sweeper: nlsysid

# one MLflow experiment per task
task_name: dev${nlsysid.quick:"","_quick"}
seed: 0
# shorter horizons and fewer epochs (tests, replication quick mode): every value written
# as ${nlsysid.quick:<full>,<quick>} takes its second form
quick: false
tags: []
run_name: ${hydra:runtime.choices.plant}-${hydra:runtime.choices.excitation}-${hydra:runtime.choices.method}-s${seed}
# what a run stores besides params, metrics and tags
artifacts:
  predictions: true   # predictions.csv: t, u, y_true, y_pred, test
  figure: true        # figures/true_vs_predicted.png
# check every job of a sweep before the first one starts (see nlsysid.callbacks)
validate_sweep: true
# a job whose key already has this many FAILED runs in the store is not run again when
# the sweep is resumed (an integer >= 1); null: every resume runs a failed job again
max_failures: null
