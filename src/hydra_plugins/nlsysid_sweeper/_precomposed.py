"""Jobs started from the check's compositions: a config loader that hands out the
snapshots, and the joblib launch loop that gives each task its own."""

import logging
import pickle
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

log = logging.getLogger("hydra_plugins.nlsysid_sweeper.nlsysid_sweeper")

#: the hydra-joblib-launcher whose launch loop :func:`launch_joblib_precomposed` follows
JOBLIB_LAUNCHER_VERSION = "1.2.0"


class Precomposed:
    """A config loader that hands out the configs the sweep's check composed.

    ``load_sweep_config(master, overrides)`` returns the unpickled snapshot of the job
    with those ``overrides`` (each once: a second call composes), and composes through
    ``loader`` for a job without one; every other attribute is ``loader``'s. The
    snapshot was composed from the same master config and overrides by the same loader;
    like Hydra's ``load_sweep_config`` it then gets the master's resolver cache as it
    is *now* (the sweep's ``${now:...}`` values, resolved on the master after the
    check), so the job runs with the config that call would return.
    """

    def __init__(self, loader: Any, snapshots: dict[tuple[str, ...], bytes]) -> None:
        self.loader = loader
        self.snapshots = dict(snapshots)

    def load_sweep_config(
        self, master_config: DictConfig, sweep_overrides: list[str]
    ) -> DictConfig:
        blob = self.snapshots.pop(tuple(sweep_overrides), None)
        if blob is None:
            return self.loader.load_sweep_config(master_config, sweep_overrides)
        cfg: DictConfig = pickle.loads(blob)
        OmegaConf.copy_cache(from_config=master_config, to_config=cfg)
        return cfg

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name in ("loader", "snapshots"):
            raise AttributeError(name)  # (while unpickling, before __dict__ is set)
        return getattr(self.loader, name)


def launch_joblib_precomposed(
    launcher: Any,
    job_overrides: Sequence[Sequence[str]],
    initial_job_idx: int,
    snapshots: dict[tuple[str, ...], bytes],
) -> Any:
    """Hydra's joblib launch (``hydra_joblib_launcher._core.launch``, 1.2.0) with each
    job's task given a :class:`Precomposed` loader holding only that job's snapshot
    (the launcher pickles the loader into every task)."""
    from hydra.core.singleton import Singleton
    from hydra.core.utils import configure_log, filter_overrides, setup_globals
    from hydra_plugins.hydra_joblib_launcher._core import (
        execute_job,
        process_joblib_cfg,
    )
    from joblib import Parallel, delayed

    setup_globals()
    context = launcher.hydra_context
    configure_log(launcher.config.hydra.hydra_logging, launcher.config.hydra.verbose)
    sweep_dir = Path(str(launcher.config.hydra.sweep.dir))
    sweep_dir.mkdir(parents=True, exist_ok=True)
    joblib_cfg = launcher.joblib
    joblib_cfg["backend"] = "loky"
    process_joblib_cfg(joblib_cfg)
    log.info(
        "Joblib.Parallel(%s) is launching %d jobs",
        ",".join(f"{k}={v}" for k, v in joblib_cfg.items()),
        len(job_overrides),
    )
    log.info("Launching jobs, sweep output dir : %s", sweep_dir)
    for idx, overrides in enumerate(job_overrides):
        log.info("\t#%d : %s", idx, " ".join(filter_overrides(overrides)))
    singleton_state = Singleton.get_state()
    return Parallel(**joblib_cfg)(
        delayed(execute_job)(
            initial_job_idx + idx,
            overrides,
            job_context(context, overrides, snapshots),
            launcher.config,
            launcher.task_function,
            singleton_state,
        )
        for idx, overrides in enumerate(job_overrides)
    )


def job_context(
    context: Any, overrides: Sequence[str], snapshots: dict[tuple[str, ...], bytes]
) -> Any:
    """``context`` (a HydraContext) with a :class:`Precomposed` loader that holds only
    the snapshot of the job with ``overrides`` (none if it has none)."""
    from hydra.types import HydraContext

    key = tuple(overrides)
    own = {key: snapshots[key]} if key in snapshots else {}
    loader = Precomposed(context.config_loader, own)
    return HydraContext(config_loader=loader, callbacks=context.callbacks)
