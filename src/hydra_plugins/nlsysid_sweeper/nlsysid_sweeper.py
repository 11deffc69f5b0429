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
   instead of composing them again (on the paper grid composing costs about 40 times
   the snapshot's pickle round trip, ``bench/sweep_profile.py --compose``;
   :class:`Precomposed`). The launcher still composes a job the check derived from
   another's composition (plain values only: Hydra's own record of the job,
   ``hydra.overrides`` and ``hydra.job.override_dirname``, is that of the job it was
   derived from) and a job a joblib worker checked (a config composed there does not
   pickle there). Other launchers compose every job, as Hydra's do.

Set ``validate_sweep=false`` to fall back to Hydra's composition-only check.
"""

import contextlib
import copy
import functools
import logging
import os
import pickle
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional  # noqa: UP035 - OmegaConf reads these

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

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


def _split(override: str) -> tuple[str, str]:
    key, _, value = override.partition("=")
    return key.lstrip("+~"), value


def order_jobs(
    jobs: Sequence[Sequence[str]], order: dict[str, Sequence[str]] | None
) -> list[list[str]]:
    """``jobs`` sorted (stably) by the rank of their values in ``order``."""
    if not order:
        return [list(j) for j in jobs]
    ranks = {k: {str(v): i for i, v in enumerate(vals)} for k, vals in order.items()}

    def key(job: Sequence[str]) -> tuple[int, ...]:
        values = dict(_split(o) for o in job)
        return tuple(
            r.get(values.get(k, ""), len(r)) if k in values else len(r)
            for k, r in ranks.items()
        )

    return [list(j) for j in sorted(jobs, key=key)]


def _value_overrides(
    overrides: Sequence[str], config_loader: Any
) -> tuple[tuple[str, ...], dict[str, Any]] | None:
    """``(signature, values)``: the overrides that select configs (groups, ``hydra``
    keys, additions and deletions) and the plain ``key=value`` changes, parsed as Hydra
    parses them. None if an override cannot be split this way."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import OverrideType

    try:
        parsed = OverridesParser.create().parse_overrides(list(overrides))
    except Exception:
        return None
    repo = getattr(config_loader, "repository", None)
    signature, values = [], {}
    for text, ov in zip(overrides, parsed, strict=True):
        key = ov.key_or_group
        plain = (
            ov.type == OverrideType.CHANGE
            and ov.package is None
            and not key.startswith("hydra")
            and repo is not None
            and not repo.group_exists(key)
        )
        if plain:
            try:
                values[key] = ov.value()
            except Exception:
                plain = False
        if not plain:
            signature.append(text)
    signature.append("|" + ",".join(sorted(values)))
    return tuple(signature), values


def compose_jobs(
    jobs: Sequence[tuple[int, Sequence[str]]],
    config_loader: Any,
    master: DictConfig,
    snapshots: dict[int, bytes] | None = None,
) -> Iterator[tuple[int, DictConfig]]:
    """``(index, config)`` of every job, as Hydra's launchers compose it
    (``config_loader.load_sweep_config``), composing once per signature: a job whose
    selection overrides match an earlier job's gets a copy of that config with its own
    plain values set (Hydra, too, sets them after composing).

    ``snapshots``, if given, receives ``{index: pickle}`` of every config composed from
    scratch, as composed (before the caller uses it); a derived copy gets none, as its
    ``hydra`` node still records the other job's overrides."""
    composed: dict[tuple[str, ...], DictConfig] = {}
    for idx, overrides in jobs:
        split = _value_overrides(overrides, config_loader)
        cfg = None
        if split is not None and split[0] in composed:
            cfg = copy.deepcopy(composed[split[0]])
            try:
                for key, value in split[1].items():
                    OmegaConf.update(cfg, key, value, merge=False)
            except Exception:  # let Hydra compose it and say what is wrong
                cfg = None
        if cfg is None:
            cfg = config_loader.load_sweep_config(master, list(overrides))
            if split is not None:
                composed[split[0]] = cfg
            if snapshots is not None:
                try:
                    snapshots[idx] = pickle.dumps(cfg, protocol=pickle.HIGHEST_PROTOCOL)
                except Exception as exc:  # the launcher composes this job itself
                    log.debug("no snapshot of job %d: %s", idx, exc)
        yield idx, cfg


#: what a job imports besides Hydra: the tracking store, torch, pysindy, matplotlib, the
#: methods. Not ``torch._dynamo`` (with sympy, 1.2 s of the server's 7 s in a scratch
#: timing, on the path to the first job): a ``torch.optim`` optimiser imports it when built, and N3ARX's
#: default training builds none (``nlsysid.identify.mlp_adam``); only its opt-in Adam
#: fine-tuning does, and imports it then
PRELOAD = (
    "nlsysid.experiment",
    "nlsysid.tracking",
    "mlflow",
    "mlflow.store.tracking.sqlalchemy_store",
    "torch",
    "pysindy",
    "matplotlib.pyplot",
    "nlsysid.identify.ksindyc",
    "nlsysid.identify.n3arx",
    "nlsysid.identify.nl2sq",
    "nlsysid.identify.sindyc",
)


def _warm_imports() -> None:
    """Import in a joblib worker what its jobs will import (:data:`PRELOAD`; a no-op in a
    worker forked from the preloaded fork server). Besides saving the first job that
    time, this matters because loky measures a worker's memory after its first task and
    restarts a worker whose memory then grows by more than 300 MB as "leaking": without
    these imports the first job's imports (torch alone is about that) restarted both
    workers, and the replacements imported everything again."""
    import contextlib
    import importlib

    for name in PRELOAD:
        with contextlib.suppress(ImportError):
            importlib.import_module(name)


def start_fork_server(n_jobs: int) -> str | None:
    """Make loky start its workers from a fork server that has imported :data:`PRELOAD`.

    loky's default start method execs a fresh interpreter per worker, so each worker
    imports torch, mlflow and pysindy itself (about 3 s of CPU each); forked from one
    preloaded server they start with those imports done. The server is started now, so
    it imports while this process checks the sweep. It gets the thread limits loky would
    give its workers (``OMP_NUM_THREADS`` etc. = cores / workers; loky cannot pass an
    environment to forkserver workers). Returns loky's previous start method (to restore
    with :func:`restore_start_method`), or None where there is no fork server (Windows)
    or loky's start method was already chosen.
    """
    import multiprocessing as mp
    from multiprocessing import forkserver

    try:
        from joblib._parallel_backends import LokyBackend
        from joblib.externals.loky.backend import context
    except ImportError:  # pragma: no cover - joblib is a dependency of the launcher
        return None
    if "forkserver" not in mp.get_all_start_methods():
        return None
    previous = context.get_start_method()
    if previous is not None:  # someone chose one: leave it
        return None
    env = LokyBackend()._prepare_worker_env(n_jobs=max(1, n_jobs))
    saved = {k: os.environ.get(k) for k in env}
    mp.get_context("forkserver").set_forkserver_preload(list(PRELOAD))
    os.environ.update(env)
    try:
        forkserver.ensure_running()
    except Exception as exc:  # workers are then started loky's usual way
        log.debug("fork server not started: %s", exc)
        return None
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    context.set_start_method("forkserver", force=True)
    return "loky"


def restore_start_method(method: str | None) -> None:
    """Undo :func:`start_fork_server` (loky's default start method again)."""
    if method is None:
        return
    from joblib.externals.loky.backend import context

    context.set_start_method(None, force=True)


def check_jobs(
    jobs: Sequence[tuple[int, Sequence[str]]],
    config_loader: Any,
    master: DictConfig,
    singleton_state: dict[Any, Any] | None = None,
    snapshots: dict[int, bytes] | None = None,
) -> tuple[int, str] | None:
    """Compose and build every job; ``(index, message)`` of the first bad one, or None.

    Runs in this process or in a joblib worker (``singleton_state`` restores Hydra's
    global state there, as Hydra's joblib launcher does for a job). Composition errors
    (an unknown group option) propagate as Hydra's own exceptions. ``snapshots``: see
    :func:`compose_jobs`.
    """
    from hydra.core.hydra_config import HydraConfig
    from hydra.core.singleton import Singleton
    from hydra.core.utils import setup_globals

    from nlsysid.config import ConfigError, build

    if singleton_state is not None:
        setup_globals()
        Singleton.set_state(singleton_state)
        _warm_imports()
    for idx, cfg in compose_jobs(jobs, config_loader, master, snapshots):
        HydraConfig.instance().set_config(cfg)
        task = OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"])
        try:
            build(task)
        except ConfigError as exc:
            return idx, str(exc)
    return None


#: the hydra-joblib-launcher whose launch loop :func:`launch_joblib_precomposed` follows
JOBLIB_LAUNCHER_VERSION = "1.2.0"


def _worker_up() -> None:
    """A no-op task: it returns once a joblib worker is up to run it."""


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


def _migrate_store(tracking: dict[str, Any], uri: str) -> None:
    """Create and migrate the store at ``uri`` (the ``tracking`` config's tracker)."""
    from hydra.utils import instantiate

    instantiate(tracking, tracking_uri=uri).prepare()


class _EarlyStore:
    """Migrate a not yet existing SQLite store meanwhile, into a temporary file.

    With a running fork server the migration runs in a process forked from it (mlflow is
    imported there already, and the migration then takes no time from this process's
    interpreter lock, which the check needs); otherwise in a thread here. :meth:`finish`
    renames the file into place (``keep``, and if no store appeared meanwhile) or
    removes it. Any failure only means the store is migrated later, as usual.
    """

    def __init__(self, config: DictConfig, fork_server: bool = False) -> None:
        self.tmp: Path | None = None
        self.db: Path | None = None
        self.thread: threading.Thread | None = None
        self.ok = False
        try:
            uri = str(config.tracking.tracking_uri)
            tracking = OmegaConf.to_container(config.tracking, resolve=True)
        except Exception:
            return
        if not uri.startswith("sqlite:///") or not isinstance(tracking, dict):
            return
        db = Path(uri[len("sqlite:///") :])
        if db.exists() or (not db.parent.exists() and not _mkdir(db.parent)):
            return
        self.db = db
        self.tmp = db.with_name(f".{db.name}.{os.getpid()}.tmp")
        args = (tracking, f"sqlite:///{self.tmp}")

        def migrate() -> None:
            try:
                if fork_server:
                    import multiprocessing as mp

                    # start() waits (off the lock) until the server has its imports
                    proc = mp.get_context("forkserver").Process(
                        target=_migrate_store, args=args, daemon=True
                    )
                    proc.start()
                    proc.join()
                    self.ok = proc.exitcode == 0
                else:
                    _migrate_store(*args)
                    self.ok = True
            except Exception as exc:  # the store is migrated later, as usual
                log.debug("early store migration failed: %s", exc)

        self.thread = threading.Thread(
            target=migrate, name="migrate-store", daemon=True
        )
        self.thread.start()

    def finish(self, keep: bool) -> bool:
        """True if the migrated store (and its experiment) is now in place."""
        if self.thread is None or self.tmp is None or self.db is None:
            return False
        self.thread.join()
        if keep and self.ok and not self.db.exists():
            os.replace(self.tmp, self.db)
            return True
        self.tmp.unlink(missing_ok=True)
        return False


def _release_workers() -> None:
    """Stop joblib's worker processes now that every job has returned: left to the
    interpreter's exit, their shutdown (torch, mlflow teardown) took about 2 s."""
    try:
        from joblib.externals.loky import reusable_executor
    except ImportError:  # pragma: no cover - joblib is a dependency of the launcher
        return
    executor = getattr(reusable_executor, "_executor", None)
    if executor is not None:
        executor.shutdown(wait=False, kill_workers=True)


def _mkdir(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return True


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
            with self._precomposed():
                return super().sweep(arguments)
        finally:
            if joblib_cfg is not None:
                _release_workers()
            restore_start_method(method)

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
        if "tracking" in config and not ready:  # (ready: prepared early, as below)
            from hydra.utils import instantiate

            try:
                instantiate(config.tracking).prepare()
            except Exception as exc:
                _abort(
                    f"tracking store {config.tracking.get('tracking_uri')} unusable: {exc}"
                )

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
