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

The config tree is the one the package ships (:func:`nlsysid.resources.conf_dir`: in a
checkout the top-level ``conf/``, in an installed wheel its copy), so the command works
from any directory; more config folders join through ``hydra.searchpath``. Every job is
one MLflow run; a job already finished in the store is skipped (see
:mod:`nlsysid.experiment`).
"""

from __future__ import annotations

import os
import sys

import hydra
from omegaconf import DictConfig

from nlsysid.config import conf_dir


@hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="config")
def main(cfg: DictConfig) -> dict[str, float]:
    """Run the job ``cfg`` with the configured tracker and return its metrics.

    A single run with an invalid config, or a tracking store it cannot open (an unknown
    URI scheme, a SQLite path under a file, an empty experiment name), prints one line
    and exits 2, as a sweep does (its sweeper checks every job and opens the store
    before the first starts)."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode
    from hydra.utils import instantiate

    from nlsysid.config import ConfigError
    from nlsysid.experiment import run_one
    from nlsysid.tracking import TrackingError

    try:
        return run_one(cfg, instantiate(cfg.tracking))
    except (ConfigError, TrackingError) as exc:
        if HydraConfig.get().mode == RunMode.MULTIRUN:
            raise
        what = (
            f"invalid config, no job started: {exc}"
            if isinstance(exc, ConfigError)
            else f"tracking store unusable, no job started: tracking.{exc}"
        )
        print(f"nlsysid-run: {what}", file=sys.stderr)
        sys.exit(2)


def cli() -> None:
    """Console entry point of ``nlsysid-run``: :func:`main`, then a quick exit.

    Once Hydra returns, every run is written and closed; what is left is the
    interpreter's slow finalisation of the loaded libraries (torch, mlflow, SQLAlchemy,
    pysindy). So the exit handlers run, logging and the standard streams are flushed,
    and the process ends with ``os._exit`` and Hydra's exit status. An interrupt
    (Ctrl-C) exits the usual way.
    """
    import atexit
    import contextlib
    import logging

    code = 0
    try:
        main()
    except SystemExit as exc:  # hydra.main exits 1 on an error it has reported
        if isinstance(exc.code, int):
            code = exc.code
        elif exc.code is not None:
            print(exc.code, file=sys.stderr)
            code = 1
    atexit._run_exitfuncs()
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):  # a closed pipe: nothing to say
            stream.flush()
    os._exit(code)


if __name__ == "__main__":  # pragma: no cover
    cli()
