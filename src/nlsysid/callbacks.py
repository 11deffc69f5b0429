"""Hydra callbacks of ``nlsysid-run`` (configured in ``conf/hydra/default.yaml``).

* :class:`PrepareSweep` — before a sweep's first job: compose and check every job's
  config (:func:`nlsysid.config.build`), so a bad value anywhere in the grid stops the
  sweep (exit status 2) before any work; then migrate the tracking store and create the
  experiment once (:func:`prepare_store`), so parallel workers never race on the SQLite
  schema. With the project's own sweeper (``hydra/sweeper=nlsysid``, the default) the
  sweeper does both (faster: see :mod:`hydra_plugins.nlsysid_sweeper.nlsysid_sweeper`)
  and this callback only sets ``HydraConfig`` (:func:`set_hydra_config`), which every
  sweeper needs; the rest serves any other sweeper.
* :class:`Progress` — "job k of n", elapsed time and an estimate of the time left, for
  any launcher: the sweep's start time and size are written to
  ``<sweep dir>/.progress.json`` and every finished job appends a line to
  ``<sweep dir>/.progress.log`` (short appends are atomic), so worker processes of the
  joblib or submitit launchers count together. A job that raised (a tracking store that
  did not answer, say) is logged as FAILED with its error's first line and recorded in
  ``<sweep dir>/failed_jobs.jsonl`` (:func:`record_failure`) by the job's own process,
  so the record stands even if the sweep's main process is gone; the project's sweeper
  adds the jobs that never returned (cancelled on a cluster) and names them all at the
  end. Running the same command again resumes them: finished jobs are skipped.

The job list is the BasicSweeper's (``hydra.sweeper.params`` then the command line, the
later value of a key winning); for other sweepers the size is unknown and only "job k"
is reported.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import sys
import time
from pathlib import Path
from typing import Any

from hydra.core.hydra_config import HydraConfig
from hydra.core.utils import JobStatus
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from nlsysid.tracking import first_line

log = logging.getLogger("nlsysid.sweep")

_STATE, _LOG = ".progress.json", ".progress.log"
#: one JSON object a line per job that did not finish (see :func:`record_failure`)
FAILED_JOBS = "failed_jobs.jsonl"


def sweep_jobs(config: DictConfig) -> list[list[str]] | None:
    """The override lists of every job of the sweep ``config`` (BasicSweeper only)."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    sweeper = config.hydra.sweeper
    if not str(sweeper.get("_target_", "")).endswith(
        ("BasicSweeper", "NlsysidSweeper")
    ):
        return None
    params = sweeper.get("params") or {}
    args = [f"{k}={v}" for k, v in params.items()]
    args += list(
        OmegaConf.to_container(config.hydra.overrides.task, resolve=False) or []
    )
    try:
        overrides = OverridesParser.create().parse_overrides(args)
        return BasicSweeper.split_arguments(overrides, None)[0]
    except Exception as exc:  # e.g. glob() sweeps need the config loader
        log.debug("cannot count the sweep's jobs: %s", exc)
        return None


def set_hydra_config(config: DictConfig) -> None:
    """Make ``${hydra:...}`` resolvable in the sweep's main process.

    Hydra sets ``HydraConfig`` only for each job, so before the first job the main
    process cannot resolve the default ``paths.root_dir: ${hydra:runtime.cwd}``, which
    ``hydra.sweep.dir`` and a launcher's folders (submitit's ``submitit_folder``) read.
    """
    HydraConfig.instance().set_config(config)


def record_failure(
    sweep_dir: Path, job: int, overrides: list[str], error: str, resume: str = ""
) -> None:
    """Append the job ``job`` (0-based) that did not finish to the sweep's local record,
    ``<sweep_dir>/failed_jobs.jsonl``: its overrides, its error's first line and a
    command that runs it again (one line, one ``write``: appends from several processes
    do not interleave)."""
    line = {"job": job, "overrides": overrides, "error": error, "resume": resume}
    sweep_dir.mkdir(parents=True, exist_ok=True)
    fd = os.open(sweep_dir / FAILED_JOBS, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, (json.dumps(line) + "\n").encode())
    finally:
        os.close(fd)


def recorded_failures(sweep_dir: Path) -> dict[int, dict[str, Any]]:
    """The sweep's local record of jobs that did not finish: job number -> its entry."""
    try:
        text = (sweep_dir / FAILED_JOBS).read_text()
    except OSError:
        return {}
    out: dict[int, dict[str, Any]] = {}
    for line in text.splitlines():
        with contextlib.suppress(ValueError, KeyError, TypeError):
            entry = json.loads(line)
            out[int(entry["job"])] = entry
    return out


def resume_command(config: DictConfig) -> str:
    """The command line that runs the sweep ``config`` again (finished jobs skipped)."""
    hydra = OmegaConf.to_container(config.hydra.overrides.hydra, resolve=False) or []
    task = OmegaConf.to_container(config.hydra.overrides.task, resolve=False) or []
    given = [str(o) for o in [*hydra, *task] if o != "hydra.mode=MULTIRUN"]
    return " ".join(["nlsysid-run", "-m", *given])


def _clock(seconds: float) -> str:
    s = round(seconds)
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}"


class PrepareSweep(Callback):
    """Prepare the tracking store and validate every job before a sweep starts."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        from nlsysid.config import ConfigError, build, compose

        # first, for every sweeper: the sweeper's and launcher's settings resolve
        # ${hydra:...} (the default paths.root_dir) when they are instantiated next
        set_hydra_config(config)
        if str(config.hydra.sweeper.get("_target_", "")).endswith("NlsysidSweeper"):
            return  # the sweeper checks the jobs and prepares the store itself
        jobs = sweep_jobs(config)
        if config.get("validate_sweep", True) and jobs:
            name = config.hydra.job.config_name or "config"
            t0 = time.perf_counter()
            try:
                for overrides in jobs:
                    try:
                        build(compose(overrides, config_name=name))
                    except ConfigError as exc:
                        _abort(
                            f"invalid config, no job started: {exc} [job: {' '.join(overrides)}]"
                        )
            finally:
                HydraConfig.instance().set_config(config)  # compose() replaced it
            log.info(
                "checked the configs of %d jobs in %.1f s",
                len(jobs),
                time.perf_counter() - t0,
            )
        prepare_store(config)


def prepare_store(config: DictConfig) -> None:
    """Migrate the tracking store and create the experiment once, before any job (so
    parallel workers never race on the SQLite schema); exit (status 2) with one line
    naming the setting if the store cannot be used."""
    from hydra.utils import instantiate

    from nlsysid.tracking import TrackingError

    if "tracking" not in config:
        return
    try:
        instantiate(config.tracking).prepare()
    except TrackingError as exc:
        _abort(f"tracking store unusable, no job started: tracking.{exc}")
    except Exception as exc:
        _abort(f"tracking store {config.tracking.get('tracking_uri')} unusable: {exc}")


def _abort(message: str) -> None:
    """Stop the sweep before any job. Hydra turns an ``Exception`` raised in a callback
    into a warning and carries on, so this exits (status 2) instead."""
    print(f"nlsysid-run: {message}", file=sys.stderr)
    raise SystemExit(2)


class Progress(Callback):
    """Log "job k of n", elapsed time and time left during a sweep."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        set_hydra_config(config)  # (also when configured without PrepareSweep)
        jobs = sweep_jobs(config)
        sweep_dir = Path(str(config.hydra.sweep.dir))
        sweep_dir.mkdir(parents=True, exist_ok=True)
        state = {"n_jobs": None if jobs is None else len(jobs), "t0": time.time()}
        (sweep_dir / _STATE).write_text(json.dumps(state))
        (sweep_dir / _LOG).unlink(missing_ok=True)
        log.info("sweep of %s jobs -> %s", state["n_jobs"] or "?", sweep_dir)

    @staticmethod
    def _where(config: DictConfig) -> tuple[Path, dict[str, Any]] | None:
        try:
            hc = HydraConfig.get()
        except ValueError:
            return None
        if hc.mode != RunMode.MULTIRUN:
            return None
        sweep_dir = Path(str(hc.sweep.dir))
        try:
            state = json.loads((sweep_dir / _STATE).read_text())
        except (OSError, ValueError):
            state = {"n_jobs": None, "t0": None}
        return sweep_dir, state

    def on_job_start(self, config: DictConfig, **kwargs: Any) -> None:
        where = self._where(config)
        if where is None:
            return
        _, state = where
        hc = HydraConfig.get()
        log.info(
            "job %d of %s started: %s",
            hc.job.num + 1,
            state["n_jobs"] or "?",
            " ".join(hc.overrides.task),
        )

    def on_job_end(self, config: DictConfig, job_return: Any, **kwargs: Any) -> None:
        where = self._where(config)
        if where is None:
            return
        sweep_dir, state = where
        hc = HydraConfig.get()
        failed = getattr(job_return, "status", None) == JobStatus.FAILED
        if failed:
            error = first_line(job_return._return_value)
            overrides = list(hc.overrides.task)
            log.error(
                "job %d of %s FAILED: %s [%s]",
                hc.job.num + 1,
                state.get("n_jobs") or "?",
                error,
                " ".join(overrides),
            )
            # this job alone, as a single run (skipped if another run finished it)
            resume = " ".join(["nlsysid-run", *overrides])
            record_failure(sweep_dir, hc.job.num, overrides, error, resume)
        fd = os.open(sweep_dir / _LOG, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, f"{hc.job.num}\n".encode())
        finally:
            os.close(fd)
        done = len((sweep_dir / _LOG).read_text().split())
        n, t0 = state.get("n_jobs"), state.get("t0")
        elapsed = time.time() - t0 if t0 else float("nan")
        word = "failed" if failed else "done"
        msg = (
            f"job {hc.job.num + 1} of {n or '?'} {word}; {done} of {n or '?'} finished"
        )
        if t0:
            msg += f", elapsed {_clock(elapsed)}"
            if n and done:
                msg += f", about {_clock(elapsed / done * max(n - done, 0))} left"
        value = getattr(job_return, "_return_value", None)
        if isinstance(value, dict) and "test/rmse" in value:
            msg += f" (test RMSE {value['test/rmse']:.4g})"
        log.info(msg)
