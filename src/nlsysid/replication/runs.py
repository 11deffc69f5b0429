"""Tracked runs as one tidy frame: the MLflow store read once (the only user of mlflow here).

The inputs are the MLflow runs the experiment engine wrote (one run per job: tags
``plant, excitation, method, protocol, seed, canm_level, status``; params with the
flattened config, among them the noise SNR and the training fraction; metrics
``test/rmse, test/nrmse, test/fit_percent, train/rmse, canm/delta0, time/fit_s,
time/fit_cpu_s, time/simulate_s, data/n_train, model/complexity``; a predictions CSV
artifact). The per-output metrics a run also holds (``test/rmse/<output>`` ...) are not
read: the frame's columns are the aggregates, a SISO run's one channel. A metric a run
lacks is NaN in its column: a store written before
``time/fit_cpu_s`` existed reads with ``time_fit_cpu_s`` NaN, and the timing claims say
"not available" for it. Everything
downstream (:mod:`~nlsysid.replication.tables`, the claims, the figures) works on the
frame :func:`load_runs` returns and never touches the store.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from nlsysid.tracking import from_store

#: MLflow metric name -> column of the runs frame
METRICS = {
    "test/rmse": "test_rmse",
    "test/nrmse": "test_nrmse",
    "test/fit_percent": "test_fit_percent",
    "train/rmse": "train_rmse",
    "canm/delta0": "canm_delta0",
    "time/fit_s": "time_fit_s",
    "time/fit_cpu_s": "time_fit_cpu_s",
    "time/simulate_s": "time_simulate_s",
    "data/n_train": "data_n_train",
    "data/excitation_order": "data_excitation_order",
    "model/complexity": "model_complexity",
}
TAGS = ("plant", "excitation", "method", "protocol", "seed", "canm_level", "status")
#: columns identifying one job; runs repeating a key keep the latest (a store holding
#: two configurations of one cell, e.g. other hyperparameters, reports the newer one)
KEY = (
    "quick",
    "plant",
    "excitation",
    "method",
    "protocol",
    "seed",
    "train_fraction",
    "noise_snr",
    "mismatch",
)
#: columns of ``runs.csv`` (the tidy runs frame written with the tables)
RUN_COLUMNS = (
    "run_id",
    "experiment",
    *TAGS,
    "train_fraction",
    "noise_snr",
    "mismatch",
    *METRICS.values(),
    "quick",
    "config_key",
    "code_version",
    "start_time",
    "channels",
)
#: param-name endings that hold the training fraction / the noise SNR (dB)
FRACTION_PARAMS = ("train_fraction",)
SNR_PARAMS = ("snr_db", "snr")


class ReplicationError(RuntimeError):
    """The tracked runs cannot give the asked-for table (the message says what is missing)."""


def _to_float(value: Any) -> float:
    if value is None:
        return math.nan
    s = str(value).strip().lower()
    if s in ("", "none", "null", "nan"):
        return math.nan
    try:
        return float(s)
    except ValueError:
        return math.nan


def _by_suffix(params: dict[str, str], suffixes: Sequence[str]) -> str | None:
    """The value of the first param whose dotted name ends with one of ``suffixes``."""
    for suf in suffixes:
        for k in sorted(params):
            if k == suf or k.endswith("." + suf) or k.endswith("/" + suf):
                return params[k]
    return None


#: per-channel metric and tag prefixes a MIMO run logs (``test/rmse/<output>``,
#: ``canm/delta0/<input>/<output>``, tag ``canm_level/<input>/<output>``)
CHANNEL_PREFIXES = ("test/", "train/", "canm/delta0/", "canm_level/", "canm_case/")


def _channels(metrics: dict[str, float], tags: dict[str, str]) -> str:
    """A MIMO run's per-channel metrics and tags as one JSON text (``""`` for a run with
    one output and no Δ0 pairs, whose per-channel keys repeat the aggregates)."""
    keys = [k for k in metrics if k.startswith("test/rmse/")]
    pairs = [k for k in metrics if k.startswith("canm/delta0/")]
    if len(keys) <= 1 and not pairs:
        return ""
    out: dict[str, Any] = {
        k: from_store(v)
        for k, v in sorted(metrics.items())
        if k.count("/") >= 2 and k.startswith(CHANNEL_PREFIXES)
    }
    out.update(
        {k: v for k, v in sorted(tags.items()) if k.startswith(CHANNEL_PREFIXES)}
    )
    # inf/NaN are not JSON: written as text and read back by :func:`channels_of`
    return json.dumps(
        {
            k: v if not isinstance(v, float) or math.isfinite(v) else str(v)
            for k, v in out.items()
        },
        sort_keys=True,
    )


def channels_of(text: Any) -> dict[str, Any]:
    """The per-channel entries of a runs-frame ``channels`` cell (empty when none)."""
    if not isinstance(text, str) or not text:
        return {}
    raw = json.loads(text)
    return {k: float(v) if v in ("inf", "-inf", "nan") else v for k, v in raw.items()}


def mismatch_label(params: dict[str, Any], plant: Any) -> str:
    """The grey box's model mismatch of a run (``""``: the exact model): ``"<param>
    x<factor>"`` for a wrong parameter, the mechanism's name for a simplified one
    (``"declared"`` resolved by :mod:`nlsysid.mismatch`'s declarations)."""
    from nlsysid.mismatch import DECLARED, MECHANISMS, WRONG_PARAMS

    def text(v: Any) -> str:
        s = "" if v is None else str(v).strip()
        return "" if s.lower() in ("", "none", "null") else s

    param = text(_by_suffix(params, ("mismatch_param",)))
    mech = text(_by_suffix(params, ("mechanism",)))
    if param == DECLARED:
        param = WRONG_PARAMS.get(str(plant), param)
    if mech == DECLARED:
        mech = next(iter(MECHANISMS.get(str(plant), {})), mech)
    parts = [mech] if mech else []
    if param:
        f = _to_float(_by_suffix(params, ("mismatch_factor",)))
        parts.append(f"{param} x{f:g}")
    return "; ".join(parts)


def _run_row(run: Any, experiment: str) -> dict[str, Any]:
    tags = {k: v for k, v in run.data.tags.items() if not k.startswith("mlflow.")}
    params = dict(run.data.params)
    metrics = run.data.metrics
    row: dict[str, Any] = {
        "run_id": run.info.run_id,
        "experiment": experiment,
        "run_name": run.info.run_name,
        "mlflow_status": run.info.status,
        "artifact_uri": run.info.artifact_uri,
        "start_time": run.info.start_time,
    }
    for t in TAGS:
        row[t] = tags.get(t)
    row["quick"] = (
        str(tags.get("quick", params.get("quick", "false"))).lower() == "true"
    )
    row["config_key"] = next(
        (tags[k] for k in ("job_key", "config_hash", "config_key") if k in tags),
        None,
    )
    row["code_version"] = next(
        (tags[k] for k in ("code_version", "git_sha", "version") if k in tags), None
    )
    for name, col in METRICS.items():
        row[col] = from_store(metrics[name]) if name in metrics else math.nan
    row["channels"] = _channels(metrics, tags)
    row["train_fraction"] = _to_float(_by_suffix(params, FRACTION_PARAMS))
    # the tag is the SNR the records got (the noise group's or the protocol's own,
    # realistic); the params only for runs logged before the tag existed
    snr_text = tags.get("noise_snr_db") or _by_suffix(params, SNR_PARAMS)
    snr = _to_float(snr_text)
    row["noise_snr"] = math.inf if math.isnan(snr) else snr  # no noise = infinite SNR
    row["mismatch"] = mismatch_label(params, row["plant"])
    if row["status"] is None:  # derive it when the engine did not tag it
        if run.info.status == "FAILED" or math.isnan(row["test_rmse"]):
            row["status"] = "failed"
        else:
            row["status"] = "ok" if math.isfinite(row["test_rmse"]) else "diverged"
    return row


def load_runs(
    tracking_uri: str,
    experiments: Iterable[str] | None = None,
    *,
    quick: bool | None = None,
) -> pd.DataFrame:
    """Every finished job of an MLflow store as one tidy row.

    Parameters
    ----------
    tracking_uri : str
        E.g. ``sqlite:///results/replication/mlflow.db``.
    experiments : iterable of str, optional
        MLflow experiment names to read; default all.
    quick : bool, optional
        Keep only runs of the quick mode (True) or only full runs (False; tag ``quick``);
        default both.

    Raises
    ------
    ReplicationError
        If ``tracking_uri`` names a SQLite file that does not exist.

    Returns
    -------
    pandas.DataFrame
        Columns ``run_id, experiment, run_name, mlflow_status, artifact_uri, start_time``,
        the tags ``plant ... status``, ``config_key, code_version``, the metrics (``/``
        written ``_``: ``test_rmse`` ...), ``train_fraction`` and ``noise_snr`` (inf: no
        noise), ``quick``. Jobs with the same :data:`KEY` keep the latest run. Only
        FINISHED and FAILED runs with a plant and a method tag count (a RUNNING or KILLED
        run is no result).
    """
    from mlflow.tracking import MlflowClient  # lazy: mlflow is slow to import

    if tracking_uri.startswith("sqlite:///"):
        db = Path(tracking_uri.removeprefix("sqlite:///"))
        if not db.is_file():  # reading must not create (and migrate) an empty store
            raise ReplicationError(f"no MLflow store at {db} (from {tracking_uri})")
    client = MlflowClient(tracking_uri=tracking_uri)
    wanted = None if experiments is None else set(experiments)
    exps = [
        e for e in client.search_experiments() if wanted is None or e.name in wanted
    ]
    rows: list[dict[str, Any]] = []
    for exp in exps:
        token = None
        while True:
            page = client.search_runs(
                [exp.experiment_id], max_results=5000, page_token=token
            )
            rows.extend(_run_row(r, exp.name) for r in page)
            token = page.token
            if not token:
                break
    if not rows:
        return pd.DataFrame(
            columns=[*RUN_COLUMNS, "run_name", "mlflow_status", "artifact_uri"]
        )
    frame = pd.DataFrame(rows)
    frame = frame[frame["mlflow_status"].isin(("FINISHED", "FAILED"))]
    if quick is not None:
        frame = frame[frame["quick"] == bool(quick)]
    frame = frame[frame["plant"].notna() & frame["method"].notna()].copy()
    frame["seed"] = pd.to_numeric(frame["seed"], errors="coerce").astype("Int64")
    frame = frame.sort_values("start_time", kind="stable")
    frame = frame.drop_duplicates(list(KEY), keep="last")
    # in job order, not finishing order: a mean over seeds then sums in the same order
    # in every rerun (the start times depend on the machine's load)
    frame = frame.sort_values(list(KEY), kind="stable", na_position="last")
    return frame.reset_index(drop=True)


def _local_artifacts(artifact_uri: str) -> Path | None:
    """The folder of a run's artifacts when the store keeps them on this machine."""
    from urllib.parse import unquote, urlparse

    parsed = urlparse(artifact_uri)
    if parsed.scheme == "file":
        path = Path(unquote(parsed.path))
    elif parsed.scheme == "" or (
        len(parsed.scheme) == 1 and artifact_uri[1:3] == ":\\"
    ):
        path = Path(artifact_uri)
    else:
        return None
    return path if path.is_dir() else None


def load_predictions(
    run: pd.Series | dict[str, Any], tracking_uri: str
) -> pd.DataFrame:
    """The ``predictions.csv`` artifact of one run (``t, u, y_true, y_pred, test``), with
    ``test`` as bool. Local artifact folders are read in place; others are downloaded.

    Raises
    ------
    ReplicationError
        If the run has no predictions CSV or it lacks a column.
    """
    run_id = run["run_id"]
    local = _local_artifacts(str(run.get("artifact_uri") or ""))
    path: Path | None = None
    if local is not None:
        hits = sorted(local.rglob("*pred*.csv"))
        path = hits[0] if hits else None
    else:
        from mlflow.artifacts import download_artifacts
        from mlflow.tracking import MlflowClient

        client = MlflowClient(tracking_uri=tracking_uri)
        stack, found = [""], None
        while (
            stack and found is None
        ):  # the first CSV named like predictions, any folder
            for f in client.list_artifacts(run_id, stack.pop() or None):
                if f.is_dir:
                    stack.append(f.path)
                elif f.path.endswith(".csv") and "pred" in Path(f.path).name:
                    found = f.path
                    break
        if found is not None:
            path = Path(
                download_artifacts(
                    run_id=run_id, artifact_path=found, tracking_uri=tracking_uri
                )
            )
    if path is None:
        raise ReplicationError(f"run {run_id} has no predictions CSV artifact")
    df = pd.read_csv(path)
    mask = next(
        (c for c in df.columns if "mask" in c.lower() or c.lower() == "test"), None
    )
    if mask is not None and mask != "test":
        df = df.rename(columns={mask: "test"})
    if "test" in df.columns:
        df["test"] = df["test"].astype(str).str.lower().isin(("1", "1.0", "true"))
    missing = {"t", "y_true", "y_pred"} - set(df.columns)
    if missing:
        raise ReplicationError(f"run {run_id}: predictions CSV lacks {sorted(missing)}")
    return df
