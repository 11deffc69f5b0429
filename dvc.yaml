# The replication pipeline: sweep -> tables -> figures -> report.
#   dvc repro              # everything (the sweep runs the engine; the rest only reads)
#   dvc metrics show       # the headline numbers (replication/metrics.json)
# Parameters: params.yaml (replication.*). The MLflow store is a side product in
# results/replication (gitignored, not cached); tables, figures, REPORT.md and the
# metrics are committed to git (cache: false) so a reader sees them.
stages:
  sweep:
    cmd: python replication/sweep.py --params params.yaml
    deps:
      - replication/sweep.py
      - conf
      - src/nlsysid/plants
      - src/nlsysid/identify
      - src/nlsysid/blas_threads.py
      - src/nlsysid/canm
      - src/nlsysid/config.py
      - src/nlsysid/callbacks.py
      - src/nlsysid/data.py
      - src/nlsysid/excitation_order.py
      - src/nlsysid/experiment.py
      - src/nlsysid/linear.py
      - src/nlsysid/methods.py
      - src/nlsysid/metrics.py
      - src/nlsysid/mismatch.py
      - src/nlsysid/mlflow_ui.py
      - src/nlsysid/noise.py
      - src/nlsysid/protocols.py
      - src/nlsysid/resources.py
      - src/nlsysid/signals.py
      - src/nlsysid/simulate.py
      - src/nlsysid/tracking.py
      - src/nlsysid/viz.py
      - src/nlsysid/cli/run.py
    params:
      - replication.quick
      - replication.seeds
      - replication.ablation_seeds
      - replication.experiments
      - replication.run_figures
      - replication.store
    outs:
      - ${replication.store}:
          cache: false
  tables:
    cmd: >-
      nlsysid-replicate tables --tracking-uri sqlite:///${replication.store}/mlflow.db
      --out replication --quick ${replication.quick}
    deps:
      - ${replication.store}
      - replication/paper_tables.yaml
      - src/nlsysid/replication
      - src/nlsysid/cli/replicate.py
      - src/nlsysid/canm
      - src/nlsysid/plants
    params:
      - replication.quick
    outs:
      - replication/tables:
          cache: false
  figures:
    cmd: >-
      nlsysid-replicate figures --tracking-uri sqlite:///${replication.store}/mlflow.db
      --out replication --quick ${replication.quick}
    deps:
      - ${replication.store}
      - replication/tables
      - src/nlsysid/replication
      - src/nlsysid/cli/replicate.py
    params:
      - replication.quick
    outs:
      - replication/figures:
          cache: false
  report:
    cmd: >-
      nlsysid-replicate report --tracking-uri sqlite:///${replication.store}/mlflow.db
      --out replication --metrics replication/metrics.json --quick ${replication.quick}
    deps:
      - replication/tables
      - replication/figures
      - replication/deviations.yaml
      - replication/paper_tables.yaml
      - replication/cascaded_tanks
      - replication/crosscheck
      - src/nlsysid/replication
      - src/nlsysid/cli/replicate.py
    params:
      - replication.quick
    outs:
      - replication/REPORT.md:
          cache: false
    metrics:
      - replication/metrics.json:
          cache: false
