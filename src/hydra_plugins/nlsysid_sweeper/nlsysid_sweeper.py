"""The sweeper of ``nlsysid-run`` (``hydra/sweeper=nlsysid``, the default in ``conf/``).

Hydra's :class:`~hydra._internal.core_plugins.basic_sweeper.BasicSweeper` (the same grid
syntax, ``hydra.sweeper.params`` and the same job list), with three changes that matter
for a sweep of short identification jobs:

1. **Every job is checked before any starts**: composed once (as Hydra's own check does)
   and then built by :func:`nlsysid.config.build`, so a bad value anywhere in the grid
   stops the sweep with exit status 2 and a message naming the key. This check replaces
   Hydra's composition-only check, which would compose every job a second time. Jobs
   that differ only in plain values (``seed=0,1,2``, ``protocol.train_fraction=...``)
   share one composition; the values are set on a copy, as Hydra sets them after
   composing.
2. **Longest jobs first** (``order``): jobs are sorted by the position of their override
   values in ``order`` (default: N3ARX, then NL2SQ, kSINDYc, SINDYc; within a method
   PRBS before step), stably, so that parallel workers do not end on one long job while
   the other idles. The job key (a hash of the resolved config) does not depend on the
   order.
3. **With the joblib launcher** the check is shared between this process and the
   launcher's own worker pool (the workers then start the jobs with their imports
   done): this process checks while the workers start, the workers join in once up;
   with any other launcher it runs here. Meanwhile a new tracking store is migrated
   (in a process forked from the fork server, see :class:`_EarlyStore`), so that
   parallel workers never race on the SQLite schema (a sweep that fails its check
   creates no store). The workers are forked from a fork server that imported torch,
   mlflow and pysindy once (``fork_server``, see :func:`start_fork_server`) instead of
   each importing them in a fresh interpreter.

4. **Jobs start from the check's compositions.** With the basic or the joblib launcher
   (hydra-joblib-launcher 1.2.0, whose launch loop :func:`launch_joblib_precomposed`
   follows) the check keeps a pickled snapshot of every config this process composed
   from scratch (taken before it is built), and the launcher starts those jobs from it
   instead of composing them again (composing costs far more than the snapshot's pickle
   round trip, see ``python -m bench.sweep_profile --compose``; :class:`Precomposed`). The
   launcher still composes a job the check derived from another's composition (plain
   values only: Hydra's own record of the job, ``hydra.overrides`` and
   ``hydra.job.override_dirname``, is that of the job it was derived from) and a job a
   joblib worker checked (a config composed there does not pickle there). Other
   launchers compose every job, as Hydra's do.
5. **Every job is accounted for** (:mod:`._outcomes`): a failed job does not end the
   sweep early (Hydra's loop stops at the first), the submitit launchers wait for every
   job, a cancelled one included, and the sweep ends by naming every job that did not
   finish (exit status 1; recorded in ``<sweep dir>/failed_jobs.jsonl``) and every job
   that failed in its work (a FAILED run, exit status 0 as before).

Set ``validate_sweep=false`` to fall back to Hydra's composition-only check.
"""

import contextlib
import functools
import logging
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional  # noqa: UP035 - OmegaConf reads these

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.config_store import ConfigStore

# the parts live in modules whose names start with "_": Hydra's plugin scan skips those
# (it executes every other module under hydra_plugins again, giving new classes)
from hydra_plugins.nlsysid_sweeper._check import (
    _value_overrides,
    check_jobs,
    compose_jobs,
)
from hydra_plugins.nlsysid_sweeper._fork_server import (
    PRELOAD,
    _release_workers,
    _worker_up,
    restore_start_method,
    start_fork_server,
)
from hydra_plugins.nlsysid_sweeper._ordering import order_jobs
from hydra_plugins.nlsysid_sweeper._outcomes import every_result, report
from hydra_plugins.nlsysid_sweeper._precomposed import (
    JOBLIB_LAUNCHER_VERSION,
    Precomposed,
    job_context,
    launch_joblib_precomposed,
)
from hydra_plugins.nlsysid_sweeper._store import _EarlyStore

__all__ = [
    "JOBLIB_LAUNCHER_VERSION",
    "PRELOAD",
    "NlsysidSweeper",
    "NlsysidSweeperConf",
    "Precomposed",
    "check_jobs",
    "compose_jobs",
    "job_context",
    "launch_joblib_precomposed",
    "order_jobs",
    "restore_start_method",
    "start_fork_server",
]

log = logging.getLogger(__name__)


@dataclass
class NlsysidSweeperConf:
    """Config of :class:`NlsysidSweeper` (``hydra/sweeper=nlsysid``)."""

    _target_: str = "hydra_plugins.nlsysid_sweeper.nlsysid_sweeper.NlsysidSweeper"
    max_batch_size: Optional[int] = None  # noqa: UP045
    params: Optional[Dict[str, str]] = None  # noqa: UP006, UP045
    #: key -> values, earliest first (jobs without the key keep their place after them)
    order: Dict[str, List[str]] = field(  # noqa: UP006
        default_factory=lambda: {
            "method": ["n3arx", "nl2sq", "ksindyc", "sindyc"],
            "excitation": ["prbs", "step"],
        }
    )
    #: with the joblib launcher, fork loky's workers from a preloaded fork server
    fork_server: bool = True


ConfigStore.instance().store(
    group="hydra/sweeper", name="nlsysid", node=NlsysidSweeperConf, provider="nlsysid"
)


def _abort(message: str) -> None:
    """Stop the sweep before any job (exit status 2)."""
    print(f"nlsysid-run: {message}", file=sys.stderr)
    raise SystemExit(2)


class NlsysidSweeper(BasicSweeper):
    """BasicSweeper plus whole-sweep validation, job ordering and store preparation."""

    def __init__(
        self,
        max_batch_size: int | None = None,
        params: dict[str, str] | None = None,
        order: dict[str, list[str]] | None = None,
        fork_server: bool = True,
    ) -> None:
        super().__init__(max_batch_size=max_batch_size, params=params)
        self.fork_server = bool(fork_server)
        self.order = (
            {}
            if order is None
            else {str(k): [str(v) for v in vals] for k, vals in dict(order).items()}
        )
        self._checked = False
        #: overrides -> pickled config, from the check (see :class:`Precomposed`)
        self._snapshots: dict[tuple[str, ...], bytes] = {}

    def split_arguments(self, overrides: Any, max_batch_size: int | None) -> Any:  # type: ignore[override]
        batches = BasicSweeper.split_arguments(overrides, None)
        jobs = order_jobs(batches[0] if batches else [], self.order)
        n = max_batch_size or len(jobs) or 1
        return [jobs[i : i + n] for i in range(0, len(jobs), n)]

    def sweep(self, arguments: list[str]) -> Any:
        assert self.config is not None and self.hydra_context is not None
        params = [f"{k}={v}" for k, v in (self.params or {}).items()] + list(arguments)
        from hydra.core.override_parser.overrides_parser import OverridesParser

        parser = OverridesParser.create(config_loader=self.hydra_context.config_loader)
        jobs = self.split_arguments(parser.parse_overrides(params), None)
        jobs = jobs[0] if jobs else []
        joblib_cfg = self._joblib()
        method = None
        if joblib_cfg is not None and self.fork_server and len(jobs) > 1:
            from joblib import effective_n_jobs

            method = start_fork_server(effective_n_jobs(joblib_cfg.get("n_jobs", 1)))
        try:
            self._prepare(jobs, forked=method is not None)
            with self._precomposed(), every_result(self.launcher):
                returns = self._launch_all(arguments)
        finally:
            if joblib_cfg is not None:
                _release_workers()
            restore_start_method(method)
        report(self.config, returns)
        return returns

    def _launch_all(self, arguments: list[str]) -> list[Sequence[Any]]:
        """BasicSweeper's loop (hydra-core 1.3), every job's return kept: it stops at
        the first failed one, and :func:`report` names them all instead."""
        from hydra.core.override_parser.overrides_parser import OverridesParser
        from omegaconf import OmegaConf

        params = self._parse_config() + list(arguments)
        parser = OverridesParser.create(config_loader=self.hydra_context.config_loader)
        self.overrides = self.split_arguments(
            parser.parse_overrides(params), self.max_batch_size
        )
        sweep_dir = Path(str(self.config.hydra.sweep.dir))
        sweep_dir.mkdir(parents=True, exist_ok=True)
        OmegaConf.save(self.config, sweep_dir / "multirun.yaml")
        returns: list[Sequence[Any]] = []
        initial_job_idx = 0
        while not self.is_done():
            batch = self.get_job_batch()
            self.validate_batch_is_legal(batch)
            results = self.launcher.launch(batch, initial_job_idx=initial_job_idx)
            initial_job_idx += len(batch)
            returns.append(results)
        return returns

    def _launch_mode(self) -> str | None:
        """How the launcher takes the check's snapshots: ``"basic"`` (through its
        context's loader), ``"joblib"`` (:func:`launch_joblib_precomposed`), or None
        (another launcher, or a joblib launcher other than the 1.2.0 that function
        follows: it composes every job)."""
        from hydra._internal.core_plugins.basic_launcher import BasicLauncher

        if self._joblib() is not None:
            from importlib.metadata import PackageNotFoundError, version

            try:
                ok = version("hydra-joblib-launcher") == JOBLIB_LAUNCHER_VERSION
            except PackageNotFoundError:  # pragma: no cover - it is a dependency
                ok = False
            return "joblib" if ok else None
        return "basic" if isinstance(self.launcher, BasicLauncher) else None

    @contextlib.contextmanager
    def _precomposed(self) -> Iterator[None]:
        """Let the launcher start the checked jobs from their snapshots (see
        :meth:`_launch_mode`); other launchers compose as usual."""
        from hydra.types import HydraContext

        launcher, snapshots = self.launcher, self._snapshots
        mode = self._launch_mode() if snapshots else None
        if mode is None:
            yield
            return
        context = launcher.hydra_context
        if mode == "joblib":
            launcher.launch = functools.partial(
                launch_joblib_precomposed, launcher, snapshots=snapshots
            )
        else:
            launcher.hydra_context = HydraContext(
                config_loader=Precomposed(context.config_loader, snapshots),
                callbacks=context.callbacks,
            )
        try:
            yield
        finally:
            if mode == "joblib":
                del launcher.launch  # the class's method again
            launcher.hydra_context = context
            self._snapshots = {}

    def validate_batch_is_legal(self, batch: Sequence[Sequence[str]]) -> None:
        if self._checked:  # every job was composed and built by _prepare
            return
        super().validate_batch_is_legal(batch)

    # ------------------------------------------------------------------ preparation

    def _joblib(self) -> dict[str, Any] | None:
        """The joblib launcher's Parallel arguments, or None for another launcher."""
        cfg = getattr(self.launcher, "joblib", None)
        target = str(self.config.hydra.launcher.get("_target_", ""))
        if cfg is None or not target.endswith("JoblibLauncher"):
            return None
        out = dict(cfg)
        out["backend"] = "loky"
        for k in ("pre_dispatch", "batch_size", "max_nbytes"):
            v = out.get(k)
            if isinstance(v, str) and v.isdigit():
                out[k] = int(v)
        return out

    def _prepare(self, jobs: list[list[str]], forked: bool = False) -> None:
        """Check every job, then migrate the tracking store; nothing is created for a
        sweep that fails its check. With the joblib launcher a new SQLite store is
        migrated meanwhile (:class:`_EarlyStore`; ``forked``: in a process from the fork
        server) into a temporary file that is renamed into place once every job has
        passed; the store is then ready and not prepared again here."""
        config = self.config
        validate = bool(config.get("validate_sweep", True)) and bool(jobs)
        joblib_cfg = self._joblib() if validate else None
        early = None if joblib_cfg is None else _EarlyStore(config, fork_server=forked)
        t0 = time.perf_counter()
        bad, ready, passed = None, False, False
        try:
            if validate:
                bad = self._check(jobs, joblib_cfg, forked)
            passed = bad is None  # (not when the check raised: no store either)
        finally:
            from hydra.core.hydra_config import HydraConfig

            HydraConfig.instance().set_config(config)  # composing replaced it
            if early is not None:
                ready = early.finish(keep=passed)
        if bad is not None:
            idx, message = bad
            _abort(
                f"invalid config, no job started: {message} [job: {' '.join(jobs[idx])}]"
            )
        if validate:
            self._checked = True
            log.info(
                "checked the configs of %d jobs in %.1f s%s; the launcher starts %d from"
                " the check's composition",
                len(jobs),
                time.perf_counter() - t0,
                "" if joblib_cfg is None else " (here and on the joblib workers)",
                len(self._snapshots),
            )
        if not ready:  # (ready: prepared early, as below)
            from nlsysid.callbacks import prepare_store

            prepare_store(config)

    def _check(
        self,
        jobs: list[list[str]],
        joblib_cfg: dict[str, Any] | None,
        forked: bool = False,
    ) -> tuple[int, str] | None:
        loader = self.hydra_context.config_loader
        indexed = list(enumerate(jobs))
        snapshots: dict[int, bytes] = {}
        # snapshots only for a launcher that takes them (see _launch_mode)
        keep = snapshots if self._launch_mode() is not None else None
        if joblib_cfg is None:
            bad = check_jobs(indexed, loader, self.config, snapshots=keep)
        else:
            bad = self._check_shared(indexed, loader, joblib_cfg, keep, forked)
        self._snapshots = (
            {} if bad else {tuple(jobs[i]): b for i, b in snapshots.items()}
        )
        return bad

    def _check_shared(
        self,
        indexed: list[tuple[int, list[str]]],
        loader: Any,
        joblib_cfg: dict[str, Any],
        snapshots: dict[int, bytes] | None,
        forked: bool = False,
    ) -> tuple[int, str] | None:
        """Check the jobs here and on the joblib workers at once, from a shared queue
        (``snapshots`` receives this process's, see :func:`compose_jobs`: a config
        composed on a worker does not pickle there, as Hydra's plugin scan re-imports
        the launcher's config class, so the launcher composes those jobs again).

        The workers only start once the fork server has imported torch & co. (seconds),
        so this process checks from the front of the queue meanwhile and the workers,
        once up, take from the back, one group of jobs sharing a composition at a time.
        """
        from collections import deque

        from hydra.core.singleton import Singleton
        from joblib import Parallel, delayed, effective_n_jobs

        groups: dict[tuple[str, ...], list[tuple[int, list[str]]]] = {}
        for item in indexed:
            s = _value_overrides(item[1], loader)
            groups.setdefault(s[0] if s is not None else tuple(item[1]), []).append(
                item
            )
        pending = deque(groups.values())
        lock = threading.Lock()
        state = Singleton.get_state()
        found: list[tuple[int, str]] = []
        failure: list[BaseException] = []

        def tasks() -> Iterator[Any]:
            # joblib dispatches n_jobs tasks at once, before the workers are up (the
            # fork server imports for seconds). With the fork server those are no-ops,
            # so that a group is claimed only when a worker has finished one, i.e. is
            # up and free, and this process (which keeps the snapshots) checks the rest
            # meanwhile. Without it a worker's first task must be a check group: loky
            # measures a worker's memory after its first task, and the group's imports
            # (_warm_imports) after a no-op would count as a leak and restart it
            if forked:
                for _ in range(effective_n_jobs(joblib_cfg.get("n_jobs", 1))):
                    yield delayed(_worker_up)()
            while True:
                with lock:
                    if not pending:
                        return
                    group = pending.pop()
                yield delayed(check_jobs)(group, loader, self.config, state)

        def on_workers() -> None:
            # one group per task, claimed only when a worker is free
            cfg = {**joblib_cfg, "pre_dispatch": "n_jobs", "batch_size": 1}
            try:
                found.extend(r for r in Parallel(**cfg)(tasks()) if r is not None)
            except BaseException as exc:  # re-raised here, as a local check would
                failure.append(exc)

        thread = threading.Thread(target=on_workers, name="check-workers", daemon=True)
        thread.start()
        try:
            while True:
                with lock:
                    if not pending or failure:
                        break
                    group = pending.popleft()
                bad = check_jobs(group, loader, self.config, snapshots=snapshots)
                if bad is not None:
                    found.append(bad)
        except BaseException:
            with lock:
                pending.clear()  # an error here: the workers take nothing more
            raise
        finally:
            thread.join()
        if failure:
            raise failure[0]
        return min(found) if found else None
