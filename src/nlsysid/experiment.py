"""One job from one config: simulate → Δ0 → split → fit → simulate → metrics → log.

:func:`run_one` is what ``nlsysid-run`` (and ``nlsysid-table4``) call for every job of a
sweep. One job is one MLflow run (through a :class:`nlsysid.tracking.Tracker`):

* **params**: the flattened groups ``plant.*, excitation.*, method.*, protocol.*,
  canm.*, noise.*`` plus ``seed`` and ``quick``;
* **metrics** (:data:`METRICS`): ``test/rmse`` (the paper's index, Eq. 53, in the plant
  output's unit), ``test/nrmse``, ``test/fit_percent``, ``test/r2``, ``train/rmse``,
  ``train/nrmse``, ``canm/delta0``, ``canm/t_f``, ``time/data_s``, ``time/canm_s``,
  ``time/fit_s`` (wall), ``time/fit_cpu_s`` (the fit's process CPU time, all threads),
  ``time/simulate_s``, ``data/n_train``, ``data/n_test``,
  ``model/complexity``; and per output channel (:data:`CHANNEL_METRICS`, named by the
  plant's ``output_names``) ``test/rmse/<output>``, ``test/nrmse/<output>``,
  ``test/fit_percent/<output>``, ``test/r2/<output>``, ``train/rmse/<output>``,
  ``train/nrmse/<output>``. With several outputs the aggregates ``test/rmse`` ... are
  those of :data:`nlsysid.metrics.AGGREGATES` (mean NRMSE, mean fit %, pooled RMSE);
  with one they equal the channel's values, which are logged too, so that SISO and MIMO
  runs compare under the same keys;
* **tags**: ``plant, excitation, method, protocol, noise, seed, canm_level, canm_case,
  status`` (``ok`` | ``diverged`` | ``failed``), ``job_key``, ``code_version`` (the git
  sha, else the package version), ``task_name``;
* **artifacts**: ``config.yaml`` (the resolved config), ``overrides.yaml`` (the
  command-line overrides, under Hydra), ``summary.json`` (equations or parameters),
  ``predictions.csv`` (``t, u, y_true, y_pred, test``: the test record, its noise-free
  output, the free run and the scored samples; further inputs and outputs in columns
  ``u1, ...``, ``y_true1, y_pred1, ...``, see :func:`nlsysid.viz.predictions_frame`) and
  ``figures/true_vs_predicted.png`` (one panel per output and per input).

Seeds (design.md decision 10): the config's one ``seed`` is split by
``numpy.random.SeedSequence(seed).spawn(5)`` into independent streams, in this fixed
order: ``data`` (the excitation realisation; also the Δ0 reading, which so sees the very
input the data were recorded under), ``fresh`` (the holdout protocol's second
realisation), ``noise``, ``split`` (the paper protocol's random 70/30) and ``fit`` (the
method's ``random_state``). The data of a (plant, excitation, seed, noise) cell are thus
identical for every method.

Noise: the measured records (training and test) carry the noise; the test metrics score
the free run against the noise-free output, so they measure the model, not the noise.
The noise is the ``noise`` group's, or, under a protocol that carries its own SNR
(``realistic``: ``protocol.snr_db``), the protocol's (:func:`measurement_noise`); the
tag ``noise_snr_db`` is the SNR the records got.

Outcomes: a model whose free run blows up is a FINISHED run with status ``diverged`` and
``test/rmse = inf``; any error during the job's work is a FAILED run with status
``failed`` and the error as the tag ``error`` and the artifact ``error.txt`` — the job
returns (NaN metrics) and a sweep goes on. A resumed sweep runs a failed job again
(its key has no FINISHED run), unless the config's ``max_failures`` (default null: no
cap) says how many FAILED runs of a key are enough: such a job returns NaN metrics
without a new run. A config that cannot give a job raises
:class:`nlsysid.config.ConfigError` before any work.
"""

from __future__ import annotations

import functools
import json
import logging
import math
import subprocess
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from nlsysid import resources
from nlsysid.config import (
    Components,
    build,
    flatten,
    job_key,
    resolved,
)
from nlsysid.tracking import NullTracker, Tracker

log = logging.getLogger(__name__)

#: the SeedSequence streams, in spawn order (never reorder: it would change every result)
STREAMS = ("data", "fresh", "noise", "split", "fit")

#: the scores a job logs as aggregates over the output channels and, per channel, as
#: ``<metric>/<output>`` (:func:`channel_metrics`)
CHANNEL_METRICS = (
    "test/rmse",
    "test/nrmse",
    "test/fit_percent",
    "test/r2",
    "train/rmse",
    "train/nrmse",
)

#: the metrics every job logs besides the per-channel ones; a failed job returns them
#: all (and the per-channel ones) as NaN
METRICS = (
    *CHANNEL_METRICS,
    "canm/delta0",
    "canm/t_f",
    "time/data_s",
    "time/canm_s",
    "time/fit_s",
    "time/fit_cpu_s",
    "time/simulate_s",
    "data/n_train",
    "data/n_test",
    "data/excitation_order",
    "model/complexity",
)


def channel_metrics(output_names: Sequence[str]) -> tuple[str, ...]:
    """The per-channel metric keys of a plant with outputs ``output_names``."""
    return tuple(f"{k}/{o}" for k in CHANNEL_METRICS for o in output_names)


@dataclass
class JobResult:
    """What one job produced (``run_one`` returns only ``metrics``)."""

    key: str
    status: str  # ok | diverged | failed | skipped
    metrics: dict[str, float]
    names: dict[str, str] = field(default_factory=dict)
    canm_level: str = ""
    tags: dict[str, str] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    predictions: Any = None  # the predictions DataFrame (None if skipped or failed)
    error: str = ""


# ---------------------------------------------------------------------------- provenance


@functools.cache
def code_version() -> str:
    """The git sha of the checkout the package runs from (``+dirty`` if tracked files
    changed), else (an installed wheel, or no git) the package version."""
    from nlsysid import __version__

    root = resources.checkout_root()
    if root is None:
        return __version__

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()

    try:
        sha = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
        if sha:
            return sha + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return __version__


def seed_streams(seed: int) -> dict[str, np.random.SeedSequence]:
    """The independent seed streams of a job (:data:`STREAMS`)."""
    return dict(
        zip(STREAMS, np.random.SeedSequence(seed).spawn(len(STREAMS)), strict=True)
    )


def fit_random_state(stream: np.random.SeedSequence) -> int:
    """The ``random_state`` a method gets from a seed stream (a job's stream ``fit``)."""
    return int(stream.generate_state(1)[0])


# ---------------------------------------------------------------------------- the work


def _delta0(
    c: Components, ss: np.random.SeedSequence
) -> tuple[dict[str, float], dict[str, str]]:
    """The run's Δ0 metrics and tags (:func:`nlsysid.canm.result_metrics`)."""
    from nlsysid import canm

    if c.canm is None:
        return canm.result_metrics(None)
    try:
        res = canm.delta0(c.plant, c.excitation, c.canm, rng=np.random.default_rng(ss))
    except Exception as exc:  # Δ0 is a reading beside the identification: record, go on
        log.warning("Δ0 failed: %s", exc)
        return canm.result_metrics(exc)
    return canm.result_metrics(res)


def measurement_noise(c: Components) -> Any:
    """The noise a job's measured records get: ``partial(add_measurement_noise, ...)``
    or None.

    The ``noise`` group's, unless the protocol carries its own SNR (``snr_db``, the
    realistic protocol): then the protocol's (:func:`nlsysid.config.build` has refused a
    noise group at another SNR beside it).
    """
    own = getattr(c.protocol, "snr_db", None)
    if own is None:
        return c.noise
    from nlsysid.noise import add_measurement_noise

    return functools.partial(add_measurement_noise, snr_db=float(own))


def noise_tag(noise: Any) -> str:
    """The ``noise_snr_db`` tag of a job whose records get ``noise``
    (:func:`measurement_noise`): the SNR, or ``"none"``."""
    snr = None if noise is None else noise.keywords.get("snr_db")
    return "none" if snr is None else f"{float(snr):g}"


@dataclass(frozen=True)
class JobData:
    """A job's data: identical for every method of a (plant, excitation, seed, noise,
    protocol) cell."""

    clean: Any  # the noise-free record (Trajectory)
    fresh_clean: Any  # the noise-free second realisation (holdout), else None
    split: Any  # protocols.Split of the measured (noisy) records
    truth_test: Any  # the noise-free counterpart of split.test
    t_data: float


def prepare_data(c: Components) -> JobData:
    """Simulate the records, add noise and split them (streams ``data``, ``fresh``,
    ``noise``, ``split``)."""
    from nlsysid.protocols import fresh_excitation
    from nlsysid.simulate import simulate_excitation

    ss = seed_streams(c.seed)
    plant, protocol = c.plant, c.protocol
    t0 = time.perf_counter()
    clean = simulate_excitation(
        plant, c.excitation, rng=np.random.default_rng(ss["data"])
    )
    fresh_clean = None
    if protocol.needs_fresh:
        g = np.random.default_rng(ss["fresh"])
        fresh_clean = simulate_excitation(
            plant, fresh_excitation(c.excitation, plant, g), rng=g
        )
    data, fresh = clean, fresh_clean
    noise = measurement_noise(c)
    if noise is not None:
        g = np.random.default_rng(ss["noise"])
        data = noise(clean, rng=g)
        fresh = None if fresh_clean is None else noise(fresh_clean, rng=g)
    split = protocol.split(data, fresh, np.random.default_rng(ss["split"]))
    truth_test = fresh_clean if protocol.needs_fresh else clean
    return JobData(clean, fresh_clean, split, truth_test, time.perf_counter() - t0)


def _lowest(orders: Any) -> float:
    """The least excited input's order (NaN for a record without inputs)."""
    o = np.asarray(orders)
    return float(o.min()) if o.size else math.nan


def _logged(
    scores: dict[str, dict[str, float]], keys: Sequence[str]
) -> dict[str, float]:
    """The metrics ``<split>/<name>`` (``name``: an :func:`~nlsysid.metrics.evaluate`
    key, e.g. ``rmse`` or ``rmse/x1``) from each split's scores."""
    return {k: scores[sp][name] for k in keys for sp, name in [k.split("/", 1)]}


def execute(c: Components) -> JobResult:
    """The job's work on built components, without tracking (may raise)."""
    from nlsysid.metrics import evaluate
    from nlsysid.viz import predictions_frame

    ss = seed_streams(c.seed)
    method = c.method
    jd = prepare_data(c)
    clean, split, truth_test, t_data = jd.clean, jd.split, jd.truth_test, jd.t_data

    t0 = time.perf_counter()
    canm_metrics, canm_tags = _delta0(c, ss["data"])
    t_canm = time.perf_counter() - t0

    if "random_state" in method.get_params():
        method.set_params(random_state=fit_random_state(ss["fit"]))
    # CPU time beside wall time: on a shared machine wall time counts the other
    # processes' share of the cores, CPU time (every thread of this process) does not
    t0, c0 = time.perf_counter(), time.process_time()
    method.fit(split.train, split.train_mask)
    t_fit, c_fit = time.perf_counter() - t0, time.process_time() - c0
    t0 = time.perf_counter()
    sim = method.simulate(split.test)
    t_sim = time.perf_counter() - t0
    n_warm = int(getattr(method, "n_warmup_", 0))
    outputs = c.plant.output_names
    test = evaluate(
        truth_test.y, sim.y, split.test_mask, n_warmup=n_warm, names=outputs
    )
    sim_train = sim if split.train is split.test else method.simulate(split.train)
    train = evaluate(
        clean.y, sim_train.y, split.train_mask, n_warmup=n_warm, names=outputs
    )

    blew_up = sim.meta.get("status") == "diverged"
    diverged = blew_up or not math.isfinite(test["rmse"])
    scores = {"test": test, "train": train}
    metrics = {
        **_logged(scores, CHANNEL_METRICS),
        **canm_metrics,
        "time/data_s": t_data,
        "time/canm_s": t_canm,
        "time/fit_s": t_fit,
        "time/fit_cpu_s": c_fit,
        "time/simulate_s": t_sim,
        "data/n_train": float(split.train_mask.sum()),
        "data/n_test": float(test["n_scored"]),
        "model/complexity": float(method.complexity()),
        # 0: an input is constant in the training record (a step at t = 0), so a
        # black-box model's response to another input level is an extrapolation
        "data/excitation_order": _lowest(method.excitation_order_),
    }
    if hasattr(method, "extra_metrics"):
        metrics.update(method.extra_metrics())
    metrics.update(_logged(scores, channel_metrics(outputs)))
    if diverged:
        metrics["test/rmse"] = math.inf
    if blew_up:  # the state diverged: no output's free run is a prediction
        metrics.update(dict.fromkeys((f"test/rmse/{o}" for o in outputs), math.inf))
    frame = predictions_frame(
        split.test.t, split.test.u, truth_test.y, sim.y, split.test_mask
    )
    summary = method.summary()
    if sim.meta.get("message"):
        summary = {**summary, "simulation_message": sim.meta["message"]}
    return JobResult(
        key="",
        status="diverged" if diverged else "ok",
        metrics=metrics,
        names=c.names,
        canm_level=canm_tags.get("canm_level", ""),
        tags={**canm_tags, **getattr(method, "run_tags", dict)()},
        summary=summary,
        predictions=frame,
    )


# ---------------------------------------------------------------------------- one job


def _figure(result: JobResult, c: Components) -> Any:
    from nlsysid.viz import true_vs_predicted

    n, m, p = result.names, result.metrics, c.plant
    outputs = p.output_names
    if len(outputs) == 1:
        score = f"test RMSE {m['test/rmse']:.4g}"
    else:  # each output's RMSE in its own unit
        score = "test RMSE " + ", ".join(
            f"{o} {m[f'test/rmse/{o}']:.4g}" for o in outputs
        )
    return true_vs_predicted(
        result.predictions,
        title=f"{n['plant']} · {n['excitation']} · {n['method']} · {n['protocol']}: "
        + score,
        time_unit=p.time_unit,
        y_label=[f"{o} [{u}]" for o, u in zip(outputs, p.output_units, strict=True)],
        u_label=[
            f"{i} [{u}]" for i, u in zip(p.input_names, p.input_units, strict=True)
        ],
    )


def _overrides() -> list[str] | None:
    """The job's command-line overrides when run by Hydra (its ``.hydra/overrides.yaml``)."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return None
    return list(HydraConfig.get().overrides.task)


def _failed(
    key: str, names: dict[str, str], error: str, outputs: Sequence[str] = ()
) -> JobResult:
    """A failed job's result: NaN metrics (those of every output too) and the error."""
    return JobResult(
        key=key,
        status="failed",
        metrics=dict.fromkeys((*METRICS, *channel_metrics(outputs)), math.nan),
        names=names,
        error=error,
    )


def run_job(cfg: DictConfig, tracker: Tracker | None = None) -> JobResult:
    """Run (or skip, if already finished in the tracker's store) the job ``cfg``.

    Raises
    ------
    nlsysid.config.ConfigError
        Before any work, if the config cannot give a job.
    """
    tracker = tracker or NullTracker()
    c = build(cfg)
    noise = noise_tag(measurement_noise(c))
    key = job_key(cfg)
    names = c.names
    done = tracker.lookup(key)
    if done is not None:
        log.info("job %s (%s) already finished: skipped", key, cfg.get("run_name", ""))
        return JobResult(key=key, status="skipped", metrics=done, names=names)
    cap = cfg.get("max_failures")
    if cap is not None and (failed := tracker.failures(key)) >= cap:
        err = f"not run again: {failed} FAILED run(s) in the store (max_failures={cap})"
        log.warning("job %s (%s) %s", key, cfg.get("run_name", ""), err)
        return _failed(key, names, err, c.plant.output_names)
    tags = {
        **names,
        "noise_snr_db": noise,
        "seed": str(c.seed),
        "job_key": key,
        "status": "running",
        "code_version": code_version(),
        "task_name": str(cfg.get("task_name", "")),
        "quick": str(bool(cfg.get("quick", False))).lower(),
    }
    run_name = str(
        cfg.get("run_name")
        or f"{names['plant']}-{names['excitation']}-{names['method']}-s{c.seed}"
    )
    tracker.start_run(run_name, tags)
    try:
        tracker.log_params(flatten(cfg))
        tracker.log_text(OmegaConf.to_yaml(resolved(cfg)), "config.yaml")
        overrides = _overrides()
        if overrides is not None:
            tracker.log_text(OmegaConf.to_yaml(overrides), "overrides.yaml")
        result = execute(c)
        result.key = key
        tracker.set_tags({"status": result.status, **result.tags})
        tracker.log_metrics(result.metrics)
        tracker.log_text(
            json.dumps(result.summary, indent=2, default=str), "summary.json"
        )
        art = cfg.get("artifacts") or {}
        if art.get("predictions", True):
            tracker.log_text(
                result.predictions.to_csv(index=False, float_format="%.10g"),
                "predictions.csv",
            )
        if art.get("figure", True) and not isinstance(tracker, NullTracker):
            tracker.log_figure(_figure(result, c), "figures/true_vs_predicted.png")
        tracker.end_run("FINISHED")
    except KeyboardInterrupt:
        tracker.set_tags({"status": "killed"})
        tracker.end_run("KILLED")
        raise
    except Exception as exc:  # the job's failure is a result; the sweep goes on
        err = f"{type(exc).__name__}: {exc}"
        log.error("job %s failed: %s", run_name, err)
        tracker.set_tags({"status": "failed", "error": err[:4000]})
        tracker.log_text(traceback.format_exc(), "error.txt")
        tracker.end_run("FAILED")
        return _failed(key, names, err, c.plant.output_names)
    log.info(
        "%s: %s, test RMSE %.6g, Δ0 %.4g (%s), fit %.2f s",
        run_name,
        result.status,
        result.metrics["test/rmse"],
        result.metrics["canm/delta0"],
        result.canm_level,
        result.metrics["time/fit_s"],
    )
    return result


def run_one(cfg: DictConfig, tracker: Tracker | None = None) -> dict[str, float]:
    """One job from one composed config; returns its metrics (:data:`METRICS` and
    :func:`channel_metrics` of the plant's outputs).

    A job already finished in the tracker's store is skipped and its stored metrics are
    returned; a failed job returns NaN metrics (its run is recorded as FAILED).

    Parameters
    ----------
    cfg : DictConfig
        A config composed from ``conf/`` (``nlsysid-run``, or
        :func:`nlsysid.config.compose`).
    tracker : Tracker, optional
        Where the run goes; default :class:`~nlsysid.tracking.NullTracker`.

    Examples
    --------
    >>> from nlsysid.config import compose
    >>> cfg = compose(["method=arx", "quick=true", "tracking=none"])
    >>> m = run_one(cfg)
    >>> sorted(m)[:3]
    ['canm/delta0', 'canm/t_f', 'data/n_test']
    """
    return run_job(cfg, tracker).metrics
