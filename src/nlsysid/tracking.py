"""Experiment tracking behind a small interface (design.md decision 9, style.md B.4).

:class:`Tracker` is what :func:`nlsysid.experiment.run_one` talks to; :class:`NullTracker`
records nothing (tests, library use, ``nlsysid-table4``); :class:`MLflowTracker` writes one
MLflow run per job, to an embedded SQLite store by default or to a tracking server. This
is the only module that imports ``mlflow`` (lazily).

Resuming (design.md decision 10): every run carries the tag ``job_key`` (a hash of the
job's resolved config). :meth:`Tracker.lookup` returns the metrics of a FINISHED run with
that key, so a re-run sweep skips it. A run left RUNNING by a killed process is an
*orphan*: ``lookup`` marks it KILLED (tags ``orphaned=true``, ``status=killed``) and the
job runs again, so a killed sweep completes exactly what is missing when restarted. A
FAILED run does not count as finished either: a resumed sweep runs the job again, unless
the config's ``max_failures`` caps it (:meth:`Tracker.failures`). This assumes one sweep
writes a given job at a time (two concurrent sweeps of the same grid would both run it).

Infinite metrics: a diverged model's ``test/rmse`` is logged as ``inf``. MLflow's SQL
stores cannot hold inf and store ``±1.7976931348623157e308`` (the largest float) instead
(MLflow's ``sanitize_metric_value``; ``mlflow.search_runs`` returns that number);
:func:`from_store` maps those back to ``±inf`` when runs are read (``lookup`` and
:func:`nlsysid.replication.runs.load_runs` do it). NaN is stored as NaN.

SQLite under several processes (the joblib launcher): writes take a file lock; MLflow
sets SQLite's busy timeout to 20 s, so a writer waits for the lock, and one that waits
longer gets "database is locked". Every store call is then retried with jittered
back-off (``retries``). The schema is migrated once, before a sweep starts
(:meth:`MLflowTracker.prepare`, called by :class:`nlsysid.callbacks.PrepareSweep`), so
workers never migrate concurrently. For many workers or several machines use a tracking
server (``tracking=server``).
"""

from __future__ import annotations

import logging
import math
import random
import time
from collections.abc import Callable, Mapping
from typing import Any, Protocol, TypeVar, runtime_checkable

log = logging.getLogger(__name__)

T = TypeVar("T")

#: the largest float: what MLflow's SQL store writes for +inf
FLOAT_MAX = 1.7976931348623157e308
#: MLflow's LogBatch limits (params and metrics per request)
_MAX_PARAMS, _MAX_METRICS = 100, 1000


class TrackingError(RuntimeError):
    """The tracking store cannot be used; the message is one line naming the setting
    (``tracking_uri`` or ``experiment_name``)."""


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (its type's name if it has none)."""
    text = str(exc).strip()
    return text.splitlines()[0].strip() if text else type(exc).__name__


def from_store(value: float) -> float:
    """A metric as read from MLflow, with the SQL store's inf sentinel mapped back."""
    if value >= FLOAT_MAX:
        return math.inf
    if value <= -FLOAT_MAX:
        return -math.inf
    return float(value)


@runtime_checkable
class Tracker(Protocol):
    """What a job reports to. One run at a time; every method is a no-op-safe call."""

    def prepare(self) -> None:
        """Create the store and experiment (once, before a sweep's workers start)."""

    def lookup(self, key: str) -> dict[str, float] | None:
        """Metrics of a finished run with tag ``job_key == key``, else None."""

    def failures(self, key: str) -> int:
        """How many FAILED runs with tag ``job_key == key`` the store holds."""

    def start_run(self, name: str, tags: Mapping[str, str]) -> None:
        """Open a run named ``name`` with ``tags``."""

    def log_params(self, params: Mapping[str, Any]) -> None:
        """Log parameters (flattened config values)."""

    def log_metrics(
        self, metrics: Mapping[str, float], step: int | None = None
    ) -> None:
        """Log metrics (``split/name`` keys)."""

    def set_tags(self, tags: Mapping[str, str]) -> None:
        """Set tags on the open run."""

    def log_text(self, text: str, artifact_file: str) -> None:
        """Store ``text`` as the artifact ``artifact_file``."""

    def log_figure(self, figure: Any, artifact_file: str) -> None:
        """Store a matplotlib figure as an image artifact."""

    def end_run(self, status: str = "FINISHED") -> None:
        """Close the run: FINISHED, FAILED or KILLED."""


class NullTracker:
    """Records nothing; ``lookup`` never finds a run (every job runs)."""

    def prepare(self) -> None:
        pass

    def lookup(self, key: str) -> dict[str, float] | None:
        return None

    def failures(self, key: str) -> int:
        return 0

    def start_run(self, name: str, tags: Mapping[str, str]) -> None:
        pass

    def log_params(self, params: Mapping[str, Any]) -> None:
        pass

    def log_metrics(
        self, metrics: Mapping[str, float], step: int | None = None
    ) -> None:
        pass

    def set_tags(self, tags: Mapping[str, str]) -> None:
        pass

    def log_text(self, text: str, artifact_file: str) -> None:
        pass

    def log_figure(self, figure: Any, artifact_file: str) -> None:
        pass

    def end_run(self, status: str = "FINISHED") -> None:
        pass


def _transient(exc: BaseException) -> bool:
    """Errors worth retrying: SQLite lock contention."""
    text = str(exc).lower()
    return "database is locked" in text or "database table is locked" in text


class MLflowTracker:
    """One MLflow run per job, through ``MlflowClient`` (no global active run).

    Parameters
    ----------
    tracking_uri : str
        ``sqlite:///<abs path>/mlflow.db`` (embedded store, the default config) or
        ``http://host:port`` (a tracking server).
    experiment_name : str
        MLflow experiment (one per ``task_name``).
    artifact_location : str or None
        Where a *new* experiment stores artifacts (the SQLite config puts them next to
        the database); None lets the server decide (it proxies artifacts).
    retries : int
        Attempts per store call on "database is locked".
    """

    def __init__(
        self,
        tracking_uri: str,
        experiment_name: str = "default",
        artifact_location: str | None = None,
        retries: int = 30,
    ) -> None:
        self.tracking_uri = tracking_uri
        self.experiment_name = experiment_name
        self.artifact_location = artifact_location
        self.retries = retries
        self._client: Any = None
        self._experiment_id: str | None = None
        self._run_id: str | None = None
        self._jitter = random.Random()  # a private generator: no global seeding

    # ------------------------------------------------------------------ plumbing

    def _call(self, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        delay = 0.05
        for attempt in range(self.retries):
            try:
                return fn(*args, **kwargs)
            except Exception as exc:
                if attempt == self.retries - 1 or not _transient(exc):
                    raise
                log.debug("mlflow store busy (%s); retry %d", exc, attempt + 1)
                time.sleep(delay * (1.0 + self._jitter.random()))
                delay = min(delay * 2.0, 2.0)
        raise AssertionError("unreachable")

    @property
    def client(self) -> Any:
        if self._client is None:
            from mlflow.tracking import MlflowClient

            self._client = MlflowClient(tracking_uri=self.tracking_uri)
        return self._client

    @property
    def experiment_id(self) -> str:
        """The experiment's id, created with the store if need be.

        Raises
        ------
        TrackingError
            If the store cannot be opened (an unknown URI scheme, a SQLite path under a
            file) or the experiment name is empty.
        """
        if self._experiment_id is None:
            name = self.experiment_name
            if not isinstance(name, str) or not name.strip():
                raise TrackingError(
                    f"experiment_name: must be a non-empty string, got {name!r}"
                )
            try:
                self._experiment_id = self._call(self._get_or_create_experiment)
            except Exception as exc:
                raise TrackingError(
                    f"tracking_uri {self.tracking_uri!r}: {first_line(exc)}"
                ) from exc
        return self._experiment_id

    def _get_or_create_experiment(self) -> str:
        """The experiment's id; a new experiment gets the UI tags of
        :func:`nlsysid.mlflow_ui.experiment_tags` (its type, a saved runs view)."""
        from nlsysid.mlflow_ui import experiment_tags

        exp = self.client.get_experiment_by_name(self.experiment_name)
        if exp is not None:
            return exp.experiment_id
        try:
            return self.client.create_experiment(
                self.experiment_name,
                artifact_location=self.artifact_location,
                tags=experiment_tags(),
            )
        except Exception:
            # another worker created it between our two calls
            exp = self.client.get_experiment_by_name(self.experiment_name)
            if exp is None:
                raise
            return exp.experiment_id

    @property
    def run_id(self) -> str:
        if self._run_id is None:
            raise RuntimeError("MLflowTracker: no open run (call start_run first)")
        return self._run_id

    # ------------------------------------------------------------------ Tracker

    def prepare(self) -> None:
        """Migrate the store's schema and create the experiment (idempotent; raises
        :class:`TrackingError` as :attr:`experiment_id` does)."""
        _ = self.experiment_id

    def _runs(self, key: str) -> list[Any]:
        experiment_id = self.experiment_id  # first: it opens the store (TrackingError)
        return self._call(
            self.client.search_runs,
            [experiment_id],
            filter_string=f"tags.job_key = '{key}'",
            max_results=100,
        )

    def lookup(self, key: str) -> dict[str, float] | None:
        runs = self._runs(key)
        finished = [r for r in runs if r.info.status == "FINISHED"]
        if finished:
            return {k: from_store(v) for k, v in finished[0].data.metrics.items()}
        for r in runs:
            if r.info.status == "RUNNING":  # left behind by a killed process
                log.warning(
                    "run %s (job %s) was left RUNNING: marked KILLED",
                    r.info.run_id,
                    key,
                )
                self._call(self.client.set_tag, r.info.run_id, "orphaned", "true")
                # the tag too: a filter on tags.status must not count it as running
                self._call(self.client.set_tag, r.info.run_id, "status", "killed")
                self._call(self.client.set_terminated, r.info.run_id, "KILLED")
        return None

    def failures(self, key: str) -> int:
        return sum(r.info.status == "FAILED" for r in self._runs(key))

    def start_run(self, name: str, tags: Mapping[str, str]) -> None:
        run = self._call(
            self.client.create_run,
            self.experiment_id,
            run_name=name,
            tags={k: str(v) for k, v in tags.items()},
        )
        self._run_id = run.info.run_id

    def log_params(self, params: Mapping[str, Any]) -> None:
        from mlflow.entities import Param

        items = [Param(k, str(v)[:6000]) for k, v in params.items()]
        for i in range(0, len(items), _MAX_PARAMS):
            self._call(
                self.client.log_batch, self.run_id, params=items[i : i + _MAX_PARAMS]
            )

    def log_metrics(
        self, metrics: Mapping[str, float], step: int | None = None
    ) -> None:
        from mlflow.entities import Metric

        ts = int(time.time() * 1000)
        items = [Metric(k, float(v), ts, step or 0) for k, v in metrics.items()]
        for i in range(0, len(items), _MAX_METRICS):
            self._call(
                self.client.log_batch, self.run_id, metrics=items[i : i + _MAX_METRICS]
            )

    def set_tags(self, tags: Mapping[str, str]) -> None:
        from mlflow.entities import RunTag

        items = [RunTag(k, str(v)[:5000]) for k, v in tags.items()]
        self._call(self.client.log_batch, self.run_id, tags=items)

    def log_text(self, text: str, artifact_file: str) -> None:
        self._call(self.client.log_text, self.run_id, text, artifact_file)

    def log_figure(self, figure: Any, artifact_file: str) -> None:
        self._call(self.client.log_figure, self.run_id, figure, artifact_file)

    def end_run(self, status: str = "FINISHED") -> None:
        self._call(self.client.set_terminated, self.run_id, status)
        self._run_id = None

    def __getstate__(self) -> dict[str, Any]:
        # picklable for process launchers: the client is rebuilt in the worker
        state = self.__dict__.copy()
        state["_client"] = None
        return state
