"""Joblib workers forked from one server that imported torch, mlflow and pysindy once,
and their release once every job has returned."""

import logging
import os

log = logging.getLogger("hydra_plugins.nlsysid_sweeper.nlsysid_sweeper")


#: what a job imports besides Hydra: the tracking store, torch, pysindy, matplotlib, the
#: methods. Not ``torch._dynamo`` (with sympy, a large share of the server's imports, on
#: the path to the first job): a ``torch.optim`` optimiser imports it when built, and
#: N3ARX's default training builds none (``nlsysid.identify.n3arx.mlp_adam``); only its opt-in
#: Adam fine-tuning does, and imports it then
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
    these imports the first job's imports (torch's alone come near that) restarted both
    workers, and the replacements imported everything again."""
    import contextlib
    import importlib

    for name in PRELOAD:
        with contextlib.suppress(ImportError):
            importlib.import_module(name)


def start_fork_server(n_jobs: int) -> str | None:
    """Make loky start its workers from a fork server that has imported :data:`PRELOAD`.

    loky's default start method execs a fresh interpreter per worker, so each worker
    imports torch, mlflow and pysindy itself (seconds of CPU each); forked from one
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


def _worker_up() -> None:
    """A no-op task: it returns once a joblib worker is up to run it."""


def _release_workers() -> None:
    """Stop joblib's worker processes now that every job has returned: left to the
    interpreter's exit, their shutdown (torch, mlflow teardown) is slow."""
    try:
        from joblib.externals.loky import reusable_executor
    except ImportError:  # pragma: no cover - joblib is a dependency of the launcher
        return
    executor = getattr(reusable_executor, "_executor", None)
    if executor is not None:
        executor.shutdown(wait=False, kill_workers=True)
