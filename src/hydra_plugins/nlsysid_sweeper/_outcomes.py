"""Every job of a sweep accounted for at its end, and every job of a submitit sweep
waited for.

Hydra's basic sweeper stops at the first failed job's return, and the submitit
launcher stops at the first job that produced no result (``scancel``, a node failure,
the time limit) while the cluster goes on running the others, so the sweep's message
named one job. Here every return is kept, a job that produced none becomes a failed
return, and :func:`report` names every job that did not finish.
"""

from __future__ import annotations

import contextlib
import logging
import math
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from hydra.core.utils import JobReturn, JobStatus

from nlsysid.callbacks import record_failure, recorded_failures, resume_command
from nlsysid.tracking import first_line

log = logging.getLogger("hydra_plugins.nlsysid_sweeper.nlsysid_sweeper")

#: the hydra-submitit-launcher whose ``launch`` ends with ``[j.results()[0] for j in
#: jobs]`` on the jobs of ``executor.map_array`` (what :func:`every_result` wraps)
SUBMITIT_LAUNCHER_VERSION = "1.2.0"


class _Waited:
    """A submitit job whose ``results()`` returns a failed :class:`JobReturn` where
    submitit raises (the job produced no result)."""

    def __init__(self, job: Any, overrides: Sequence[str]) -> None:
        self.job = job
        self.overrides = list(overrides)

    def results(self) -> list[Any]:
        try:
            return list(self.job.results())
        except Exception as exc:  # submitit's UncompletedJobError and the like
            try:
                state = self.job.state  # (CANCELLED, TIMEOUT, NODE_FAIL, ...)
            except Exception:
                state = "unknown"
            error = RuntimeError(
                f"job {self.job.job_id} ended without a result (state: {state}); "
                f"its logs: {Path(self.job.paths.stderr).parent}"
            )
            error.__cause__ = exc
            ret = JobReturn(overrides=self.overrides, status=JobStatus.FAILED)
            ret.return_value = error
            return [ret]


@contextlib.contextmanager
def every_result(launcher: Any) -> Iterator[None]:
    """While a sweep runs, let a submitit launcher wait for every job (see the module
    docstring); other launchers, and other versions of this one, are left as they are."""
    from importlib.metadata import PackageNotFoundError, version

    cls = type(launcher)
    try:
        ok = cls.__module__.startswith("hydra_plugins.hydra_submitit_launcher") and (
            version("hydra-submitit-launcher") == SUBMITIT_LAUNCHER_VERSION
        )
    except PackageNotFoundError:
        ok = False
    if not ok:
        yield
        return
    import submitit

    original = submitit.AutoExecutor

    class Executor(original):  # type: ignore[misc, valid-type]
        def map_array(self, fn: Any, *iterables: Any) -> list[Any]:
            jobs = super().map_array(fn, *iterables)
            return [_Waited(j, o) for j, o in zip(jobs, iterables[0], strict=True)]

    submitit.AutoExecutor = Executor
    try:
        yield
    finally:
        submitit.AutoExecutor = original


def _work_failed(value: Any) -> bool:
    """A job that returned NaN metrics: it failed in its work (a FAILED run)."""
    rmse = value.get("test/rmse") if isinstance(value, dict) else None
    return isinstance(rmse, float) and math.isnan(rmse)


def report(config: Any, returns: Sequence[Sequence[JobReturn]]) -> None:
    """Name every job that did not finish (and every job that failed in its work) and
    exit with status 1 if any did not finish: a job that raised, or that produced no
    result. Such jobs are in ``<sweep dir>/failed_jobs.jsonl``, and running the same
    command again resumes them. A job that failed in its work is a FAILED run in the
    store, a result: the exit status stays 0, as before."""
    sweep_dir = Path(str(config.hydra.sweep.dir))
    recorded = recorded_failures(sweep_dir)
    flat = [r for batch in returns for r in batch]
    lost, work = [], []
    for num, ret in enumerate(flat):
        where = " ".join(ret.overrides or [])
        if ret.status == JobStatus.FAILED:
            error = first_line(ret._return_value)
            lost.append(f"  job {num + 1} [{where}]: {error}")
            if num not in recorded:  # (its process never got to record it)
                overrides = [str(o) for o in ret.overrides or []]
                again = " ".join(["nlsysid-run", *overrides])
                record_failure(sweep_dir, num, overrides, error, again)
        elif _work_failed(ret._return_value):
            work.append(f"  job {num + 1} [{where}]")
    if work:
        log.warning(
            "%d of %d jobs failed in their work (FAILED runs in the store, tags.error):\n%s",
            len(work),
            len(flat),
            "\n".join(work),
        )
    if lost:
        print(
            f"nlsysid-run: {len(lost)} of {len(flat)} jobs did not finish (listed in "
            f"{sweep_dir / 'failed_jobs.jsonl'}; `{resume_command(config)}` resumes "
            "them, skipping the finished ones):\n" + "\n".join(lost),
            file=sys.stderr,
        )
        raise SystemExit(1)
