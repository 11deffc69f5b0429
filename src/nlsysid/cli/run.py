"""``nlsysid-run``: the Hydra app — one job, or a sweep with ``-m``.

Examples
--------
::

    nlsysid-run                                            # CSTR · PRBS · kSINDYc, seed 0
    nlsysid-run plant=three_tank excitation=step method=nl2sq
    nlsysid-run -m experiment=paper seed=0,1,2             # the paper's grid, 3 seeds
    nlsysid-run -m experiment=paper hydra/launcher=joblib hydra.launcher.n_jobs=2
    nlsysid-run -m experiment=paper hydra/launcher=submitit_slurm hydra.launcher.partition=cpu \\
        tracking=server tracking.tracking_uri=http://mlflow.example:5000

The config tree is the repository's top-level ``conf/`` (found from the package location,
so the command works from any directory of an editable install). Every job is one MLflow
run; a job already finished in the store is skipped (see :mod:`nlsysid.experiment`).
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from nlsysid.config import conf_dir


@hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="config")
def main(cfg: DictConfig) -> dict[str, float]:
    """Run the job ``cfg`` with the configured tracker and return its metrics."""
    from hydra.utils import instantiate

    from nlsysid.experiment import run_one

    return run_one(cfg, instantiate(cfg.tracking))


if __name__ == "__main__":  # pragma: no cover
    main()
