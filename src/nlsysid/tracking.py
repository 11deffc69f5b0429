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
the config's ``max_failures`` caps it (:meth:`Tracker.failures`).

Several sweeps on one SQLite store (:mod:`nlsysid.store_locks`): the first open of the
store (schema creation) is serialised by a file lock, and the process that runs a job
holds a claim on its key from ``lookup`` until ``end_run``. A second sweep reaching that
job waits for the claim and then finds the run finished (skipped), so no job runs twice,
and ``lookup`` marks a RUNNING run an orphan only once it holds the claim, i.e. when the
run's process is gone. With a tracking server there are no such locks: one sweep per grid
at a time there (two at once would both run a job, and mark each other's runs orphans).

A tracking server that does not answer (:class:`MLflowTracker`, ``http_retries`` and
``http_timeout_s``): MLflow's own HTTP retries wait about 250 s per call before giving up;
here a call gives up after ``http_retries`` retries (about 6 s for a refused connection
at the default 3) and raises :class:`TrackingError` naming the URI. Once a server has not
answered, later calls in the same process try it once without retries, until one
succeeds, so a job (or a sweep) against a dead server fails within seconds.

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
workers never migrate concurrently, and under the schema lock (above), so neither do two
sweeps. For many workers or several machines use a tracking server (``tracking=server``).
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import random
import time
from collections.abc import Callable, Iterator, Mapping
from typing import Any, Protocol, TypeVar, runtime_checkable

from nlsysid import store_locks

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


def _unreachable(exc: BaseException) -> bool:
    """True if ``exc`` (MLflow's) comes from a server that did not answer: a refused or
    timed-out connection, or retries used up on server errors."""
    try:
        from requests.exceptions import RequestException
    except ImportError:  # pragma: no cover - mlflow depends on requests
        return False
    seen: BaseException | None = exc
    while seen is not None:
        if isinstance(seen, RequestException):
            return True
        seen = seen.__cause__ or seen.__context__
    return "max retries exceeded" in str(exc).lower()


#: server URIs that did not answer in this process (their calls are tried once, without
#: retries, until one succeeds)
_UNREACHABLE: set[str] = set()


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
    http_retries : int
        A tracking server's calls: MLflow's HTTP retries per call (backoff 2, 4, ... s:
        about 6 s for a refused connection at 3). An environment variable
        ``MLFLOW_HTTP_REQUEST_MAX_RETRIES`` set by the user wins.
    http_timeout_s : int
        A tracking server's calls: seconds each HTTP request may wait for an answer
        (``MLFLOW_HTTP_REQUEST_TIMEOUT``, which wins where set).
    """

    def __init__(
        self,
        tracking_uri: str,
        experiment_name: str = "default",
        artifact_location: str | None = None,
        retries: int = 30,
        http_retries: int = 3,
        http_timeout_s: int = 10,
    ) -> None:
        self.tracking_uri = tracking_uri
        self.experiment_name = experiment_name
        self.artifact_location = artifact_location
        self.retries = retries
        self.http_retries = http_retries
        self.http_timeout_s = http_timeout_s
        self._db = store_locks.sqlite_path(tracking_uri)
        self._client: Any = None
        self._experiment_id: str | None = None
        self._run_id: str | None = None
        self._jitter = random.Random()  # a private generator: no global seeding

    # ------------------------------------------------------------------ plumbing

    def _call(self, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        """``fn(*args, **kwargs)`` against the store: retried while SQLite is locked;
        a server that does not answer raises :class:`TrackingError` within the
        bounded HTTP retries (see the module docstring)."""
        if self._db is not None or not self.tracking_uri.startswith("http"):
            return self._retrying(fn, *args, **kwargs)
        uri = self.tracking_uri
        try:
            with self._http_settings(once=uri in _UNREACHABLE):
                out = self._retrying(fn, *args, **kwargs)
        except Exception as exc:
            if not _unreachable(exc):
                raise
            _UNREACHABLE.add(uri)
            left = "" if self._run_id is None else f" (run {self._run_id} left open)"
            raise TrackingError(
                f"tracking_uri {uri!r}: the server did not answer{left}: "
                f"{first_line(exc)}"
            ) from exc
        _UNREACHABLE.discard(uri)
        return out

    @contextlib.contextmanager
    def _http_settings(self, once: bool) -> Iterator[None]:
        """MLflow's HTTP retry settings for one call (MLflow reads them from the
        environment at each request; a variable the user set is left alone)."""
        values = {
            "MLFLOW_HTTP_REQUEST_MAX_RETRIES": 0 if once else self.http_retries,
            "MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR": 1,
            "MLFLOW_HTTP_REQUEST_BACKOFF_JITTER": 0.5,
            "MLFLOW_HTTP_REQUEST_TIMEOUT": self.http_timeout_s,
        }
        mine = {k: str(v) for k, v in values.items() if k not in os.environ}
        os.environ.update(mine)
        try:
            yield
        finally:
            for k in mine:
                os.environ.pop(k, None)

    def _retrying(self, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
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
                # the first open of a new SQLite store creates its schema: one at a time
                with store_locks.schema_lock(self._db):
                    self._experiment_id = self._call(self._get_or_create_experiment)
            except TrackingError:
                raise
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
        """Metrics of a FINISHED run of ``key``, else None (the caller runs the job).

        On a SQLite store this process first claims the job (waiting while another
        process runs it) and keeps the claim until :meth:`end_run`, or gives it up here
        if the run is finished. A RUNNING run found with the claim held is an orphan:
        it is marked KILLED."""
        _ = self.experiment_id  # first: it opens the store (TrackingError)
        if self._db is not None:
            store_locks.claim(
                self._db,
                key,
                on_wait=lambda: log.info(
                    "job %s is running in another process: waiting for it", key
                ),
            )
        runs = self._runs(key)
        finished = [r for r in runs if r.info.status == "FINISHED"]
        if finished:
            if self._db is not None:
                store_locks.release(self._db)
            return {k: from_store(v) for k, v in finished[0].data.metrics.items()}
        for r in runs:
            if r.info.status == "RUNNING":  # its process is gone (it held the claim)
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
        try:
            self._call(self.client.set_terminated, self.run_id, status)
        finally:
            self._run_id = None
            if self._db is not None:  # the job is over, whatever the store said
                store_locks.release(self._db)

    def __getstate__(self) -> dict[str, Any]:
        # picklable for process launchers: the client is rebuilt in the worker
        state = self.__dict__.copy()
        state["_client"] = None
        return state
