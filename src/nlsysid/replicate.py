"""Tracked runs → the paper's tables and figures (Tables 4-6, Figs. 2-13) and the extras.

Nothing here fits a model. The inputs are the MLflow runs the experiment engine wrote
(one run per job: tags ``plant, excitation, method, protocol, seed, canm_level,
status``; params with the flattened config, among them the noise SNR and the training
fraction; metrics ``test/rmse, test/nrmse, test/fit_percent, train/rmse, canm/delta0,
time/fit_s, time/simulate_s, data/n_train, model/complexity``; a predictions CSV
artifact). The only computations besides aggregation are CANM's Δ0 and operating point
(:mod:`nlsysid.canm`, a pure function of the plant) where the runs lack them, and the
CANM interpretation search.

This module is, with :mod:`nlsysid.tracking`, the only user of mlflow (read-only).

Aggregation rules (stated once, used by every table and by :mod:`nlsysid.report`)
-------------------------------------------------------------------------------
* A cell (plant, excitation, method, protocol[, fraction, SNR]) pools its seeds.
* ``mean``/``std`` are over the seeds whose test RMSE is finite; ``n_diverged`` and
  ``n_failed`` count the others (a diverged free run scores RMSE = inf, a failed job has
  no RMSE).
* ``rank_value`` is the mean over *all* seeds with a diverged or failed seed counted as
  +inf: a method that diverged on any seed ranks behind every method that never did.
* The best method of a cell is the paper method (kSINDYc, N3ARX, NL2SQ) with the lowest
  ``rank_value`` (ties: the lower finite mean); ``seed_wins`` counts, per method, the
  seeds on which it had the lowest RMSE.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from nlsysid import paper
from nlsysid.methods import PAPER_METHODS
from nlsysid.plants import PAPER_PLANTS
from nlsysid.tracking import from_store

#: (plant, excitation) -> the paper's figure number (Figs. 2-11)
FIGURES: dict[tuple[str, str], int] = {
    (p, e): 2 + 2 * i + j
    for i, p in enumerate(PAPER_PLANTS)
    for j, e in enumerate(("step", "prbs"))
}
#: excitation -> the RMSE-Δ0 figure number (Figs. 12-13)
DELTA0_FIGURES = {"step": 12, "prbs": 13}
#: excitation name -> the paper's symbol
EXCITATION_LABELS = {"step": "u_nom", "prbs": "u_prbs"}
METHOD_LABELS = {
    "ksindyc": "kSINDYc",
    "n3arx": "N3ARX",
    "nl2sq": "NL2SQ",
    "sindyc": "SINDYc",
    "arx": "ARX",
}
PLANT_LABELS = {
    "three_tank": "Three Tank",
    "cstr": "CSTR",
    "heat_exchanger": "HE",
    "bioreactor": "Bioreactor",
    "distillation": "DC",
}
#: MLflow metric name -> column of the runs frame
METRICS = {
    "test/rmse": "test_rmse",
    "test/nrmse": "test_nrmse",
    "test/fit_percent": "test_fit_percent",
    "train/rmse": "train_rmse",
    "canm/delta0": "canm_delta0",
    "time/fit_s": "time_fit_s",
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
)
#: columns of ``runs.csv`` (the tidy runs frame written with the tables)
RUN_COLUMNS = (
    "run_id",
    "experiment",
    *TAGS,
    "train_fraction",
    "noise_snr",
    *METRICS.values(),
    "quick",
    "config_key",
    "code_version",
    "start_time",
)
#: param-name endings that hold the training fraction / the noise SNR (dB)
FRACTION_PARAMS = ("train_fraction",)
SNR_PARAMS = ("snr_db", "snr")
#: Δ0 class limits (Eq. 8), for the figures
CLASS_LIMITS = (0.3, 0.7)


class ReplicationError(RuntimeError):
    """The tracked runs cannot give the asked-for table (the message says what is missing)."""


# ---------------------------------------------------------------------------- reading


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
    row["train_fraction"] = _to_float(_by_suffix(params, FRACTION_PARAMS))
    snr = _to_float(_by_suffix(params, SNR_PARAMS) or tags.get("noise_snr_db"))
    row["noise_snr"] = math.inf if math.isnan(snr) else snr  # no noise = infinite SNR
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


# ---------------------------------------------------------------------------- selection


def default_fraction(runs: pd.DataFrame, protocol: str) -> float:
    """The training fraction of a protocol's main runs: the most frequent one among its
    noise-free runs (the data-size ablation adds the others)."""
    sub = runs[(runs["protocol"] == protocol) & np.isinf(runs["noise_snr"])]
    if sub.empty:
        return math.nan
    fr = sub["train_fraction"].fillna(-1.0)
    v = float(fr.value_counts().idxmax())
    return math.nan if v == -1.0 else v


def main_runs(runs: pd.DataFrame, protocol: str) -> pd.DataFrame:
    """Noise-free runs of ``protocol`` at its default training fraction (Tables 4-6)."""
    frac = default_fraction(runs, protocol)
    sel = (runs["protocol"] == protocol) & np.isinf(runs["noise_snr"])
    if math.isnan(frac):
        sel &= runs["train_fraction"].isna()
    else:
        sel &= np.isclose(runs["train_fraction"].astype(float), frac)
    return runs[sel]


def method_order(methods: Iterable[str]) -> list[str]:
    """The paper's three methods first, then SINDYc, then any other, sorted."""
    present = set(methods)
    head = [m for m in (*PAPER_METHODS, "sindyc") if m in present]
    return head + sorted(present - set(head))


def plant_order(plants: Iterable[str]) -> list[str]:
    present = set(plants)
    return [p for p in PAPER_PLANTS if p in present] + sorted(
        present - set(PAPER_PLANTS)
    )


# ---------------------------------------------------------------------------- statistics


def seed_stats(
    values: Sequence[float], statuses: Sequence[str] | None = None
) -> dict[str, Any]:
    """Spread over seeds of one cell (see the module docstring for the rules)."""
    v = np.asarray(values, dtype=float)
    st = list(statuses) if statuses is not None else ["ok"] * v.size
    failed = np.array([s == "failed" for s in st], dtype=bool) | np.isnan(v)
    diverged = ~failed & (
        np.array([s == "diverged" for s in st], dtype=bool) | ~np.isfinite(v)
    )
    fin = v[~failed & ~diverged]
    return {
        "n": int(v.size),
        "n_ok": int(fin.size),
        "n_diverged": int(diverged.sum()),
        "n_failed": int(failed.sum()),
        "mean": float(fin.mean()) if fin.size else math.nan,
        "std": float(fin.std(ddof=1))
        if fin.size > 1
        else (0.0 if fin.size else math.nan),
        "min": float(fin.min()) if fin.size else math.nan,
        "max": float(fin.max()) if fin.size else math.nan,
        "rank_value": float(fin.mean()) if fin.size == v.size and v.size else math.inf,
    }


def fmt_stat(s: dict[str, Any] | pd.Series, digits: int = 4) -> str:
    """``mean ± std`` with the seeds that diverged or failed (never rounded to a target:
    ``digits`` significant figures everywhere)."""
    n = int(s.get("n", 0) or 0)
    if n == 0:
        return "—"
    n_ok, n_div, n_fail = (
        int(s.get(k, 0) or 0) for k in ("n_ok", "n_diverged", "n_failed")
    )
    if n_ok == 0:
        parts = [
            f"{k} {lab}" for k, lab in ((n_div, "diverged"), (n_fail, "failed")) if k
        ]
        return " / ".join(parts) + f" (of {n})"
    text = f"{s['mean']:.{digits}g}"
    if n_ok > 1:
        text += f" ± {s['std']:.2g}"
    bad = [f"{k}/{n} {lab}" for k, lab in ((n_div, "div."), (n_fail, "failed")) if k]
    return text + (f" ({', '.join(bad)})" if bad else "")


def fmt_num(v: float | None, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    return f"{v:.{digits}g}"


def _cells(frame: pd.DataFrame, by: list[str], value: str) -> pd.DataFrame:
    """One row per group of ``by`` with :func:`seed_stats` of ``value``."""
    rows = []
    for key, g in frame.groupby(by, sort=False, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        rows.append(
            {**dict(zip(by, key, strict=True)), **seed_stats(g[value], g["status"])}
        )
    cols = [*by, *seed_stats([]).keys()]
    return pd.DataFrame(rows, columns=cols)


def best_method(cell: pd.DataFrame) -> tuple[str | None, dict[str, int]]:
    """The best paper method of one (plant, excitation, protocol) cell and its seed wins.

    ``cell`` holds the runs of that cell (all methods, all seeds).
    """
    sub = cell[cell["method"].isin(PAPER_METHODS)]
    if sub.empty:
        return None, {}
    stats = {
        m: seed_stats(g["test_rmse"], g["status"]) for m, g in sub.groupby("method")
    }
    best = min(
        stats,
        key=lambda m: (stats[m]["rank_value"], _nan_last(stats[m]["mean"]), m),
    )
    wins: dict[str, int] = dict.fromkeys(stats, 0)
    for _, g in sub.groupby("seed"):
        r = g["test_rmse"].to_numpy(dtype=float)
        r = np.where(np.isnan(r), np.inf, r)
        if np.isfinite(r).any():
            wins[g["method"].iloc[int(np.argmin(r))]] += 1
    return best, wins


def _nan_last(v: float) -> float:
    return math.inf if math.isnan(v) else v


# ---------------------------------------------------------------------------- Table 4


def table4(runs: pd.DataFrame, protocol: str = "paper") -> pd.DataFrame:
    """Table 4 (long): test RMSE per plant × excitation × method, ours beside the paper's.

    Columns ``protocol, plant, excitation, method`` + :func:`seed_stats` +
    ``paper_rmse, ratio`` (our mean / the paper's; inf where a seed diverged).
    """
    sub = main_runs(runs, protocol)
    if sub.empty:
        return pd.DataFrame(
            columns=[
                "protocol",
                "plant",
                "excitation",
                "method",
                *seed_stats([]),
                "paper_rmse",
                "ratio",
            ]
        )
    t = _cells(sub, ["plant", "excitation", "method"], "test_rmse")
    t.insert(0, "protocol", protocol)
    t["paper_rmse"] = [
        paper.rmse(p, e, m)
        for p, e, m in zip(t["plant"], t["excitation"], t["method"], strict=True)
    ]
    t["paper_rmse"] = t["paper_rmse"].astype(float)
    t["ratio"] = (
        np.where(np.isfinite(t["rank_value"]), t["mean"], np.inf) / t["paper_rmse"]
    )
    return _sort(t)


def _sort(t: pd.DataFrame) -> pd.DataFrame:
    keys = {}
    if "plant" in t:
        order = plant_order(t["plant"])
        keys["plant"] = lambda s: s.map({p: i for i, p in enumerate(order)})
    if "excitation" in t:
        keys["excitation"] = lambda s: s.map({"step": 0, "prbs": 1}).fillna(2)
    if "method" in t:
        mo = method_order(t["method"])
        keys["method"] = lambda s: s.map({m: i for i, m in enumerate(mo)})
    by = [c for c in ("protocol", "plant", "excitation", "method") if c in t]
    return t.sort_values(
        by, key=lambda s: keys.get(s.name, lambda x: x)(s), kind="stable"
    ).reset_index(drop=True)


def table4_wide(long: pd.DataFrame) -> pd.DataFrame:
    """Table 4 as printed: one row per plant and excitation; per paper method our mean ±
    std beside the paper's value; extra methods (SINDYc ...) ours only."""
    rows = []
    methods = method_order(long["method"]) if len(long) else list(PAPER_METHODS)
    for (p, e), g in long.groupby(["plant", "excitation"], sort=False):
        row = {"Process": PLANT_LABELS.get(p, p), "Input": EXCITATION_LABELS.get(e, e)}
        by_m = {r["method"]: r for _, r in g.iterrows()}
        for m in methods:
            lab = METHOD_LABELS.get(m, m)
            row[f"{lab} ours"] = fmt_stat(by_m[m]) if m in by_m else "—"
            if m in PAPER_METHODS:
                row[f"{lab} paper"] = fmt_num(paper.rmse(p, e, m))
        rows.append(row)
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------- Tables 5-6


def _paper_state_indices(n_states: int, n_printed: int) -> list[int]:
    """Which of our states the paper prints as the operating point: all of them, or (the
    column) the first and last (x_D, x_B)."""
    if n_printed == n_states:
        return list(range(n_states))
    return [0, n_states - 1][:n_printed]


def canm_cells(
    runs: pd.DataFrame,
    plants: Sequence[str] | None = None,
    *,
    seeds: Sequence[int] = (0,),
) -> pd.DataFrame:
    """Δ0 per plant × excitation and our operating point.

    Δ0 is read from the paper-protocol runs (``canm/delta0``, one value per seed); where
    the runs lack it (a plant without runs), :func:`nlsysid.canm.delta0` (default
    reading, the plant's default horizon) is computed for ``seeds``. ``plants`` default:
    the paper's five and every tracked plant. The operating point is CANM's linearisation point (a steady state of the
    plant, no fit).

    Columns ``plant, excitation, delta0, delta0_std, n_seeds, levels`` (the class of each
    seed, ``;``-joined), ``level`` (the class of the mean), ``x_op`` (JSON list),
    ``case, source`` (``runs`` or ``canm``).
    """
    from nlsysid import canm
    from nlsysid import plants as _plants
    from nlsysid.signals import PRBS, Step

    sub = runs[runs["protocol"] == "paper"] if len(runs) else runs
    names = (
        plant_order({*PAPER_PLANTS, *sub["plant"]}) if plants is None else list(plants)
    )
    rows = []
    for p in names:
        try:
            plant = _plants.get(p)
        except KeyError:
            warnings.warn(f"plant {p!r} is not registered; no Δ0 for it", stacklevel=2)
            continue
        for exc in (Step(), PRBS()):
            g = (
                sub[(sub["plant"] == p) & (sub["excitation"] == exc.name)]
                if len(sub)
                else sub
            )
            per_seed = (
                g.dropna(subset=["canm_delta0"]).drop_duplicates("seed")
                if len(g)
                else g
            )
            ref = canm.delta0(plant, exc, seed=0)
            if len(per_seed):
                vals, source = per_seed["canm_delta0"].to_numpy(dtype=float), "runs"
            else:
                vals = np.array(
                    [canm.delta0(plant, exc, seed=int(s)).delta0 for s in seeds]
                )
                source = "canm"
            d = float(np.mean(vals))
            rows.append(
                {
                    "plant": p,
                    "excitation": exc.name,
                    "delta0": d,
                    "delta0_std": float(np.std(vals, ddof=1)) if vals.size > 1 else 0.0,
                    "n_seeds": int(vals.size),
                    "levels": ";".join(canm.classify(v) for v in vals),
                    "level": canm.classify(d),
                    "x_op": json.dumps([float(v) for v in ref.x_op]),
                    "case": ref.case,
                    "source": source,
                }
            )
    return pd.DataFrame(rows)


#: operating point: every printed coordinate within this relative distance of ours
OP_RTOL = 0.01


def table56(
    runs: pd.DataFrame, canm_frame: pd.DataFrame, excitation: str
) -> pd.DataFrame:
    """Table 5 (``step``) or Table 6 (``prbs``): ours beside the paper's, cell by cell.

    Columns ``plant, u_paper, op_ours, op_paper, op_agree, delta0, delta0_std, n_seeds,
    delta0_paper, delta0_agree, level, levels, level_paper, level_agree, best_paper_protocol,
    wins_paper_protocol, best_holdout, wins_holdout, best_paper, best_agree, best_agree_holdout``.
    ``*_agree`` are True/False, or None where our side is missing.
    """
    from nlsysid import canm
    from nlsysid import plants as _plants

    printed = paper.tables()["table5" if excitation == "step" else "table6"]
    cells = {pr: main_runs(runs, pr) for pr in ("paper", "holdout")}
    rows = []
    for _, c in canm_frame[canm_frame["excitation"] == excitation].iterrows():
        p = c["plant"]
        pp = printed.get(p, {})
        x_op = json.loads(c["x_op"])
        op_paper = [float(v) for v in pp.get("operating_point", [])]
        idx = _paper_state_indices(len(x_op), len(op_paper))
        op_ours = [x_op[i] for i in idx]
        op_agree = (
            bool(
                all(
                    abs(a - b) <= OP_RTOL * abs(b)
                    for a, b in zip(op_ours, op_paper, strict=True)
                )
            )
            if op_paper
            else None
        )
        d_paper = float(pp["delta0"]) if "delta0" in pp else math.nan
        row = {
            "plant": p,
            "u_paper": pp.get("u"),
            "u_ours": _u_label(_plants.get(p), excitation),
            "op_ours": json.dumps([round(v, 6) for v in op_ours]),
            "op_paper": json.dumps(op_paper),
            "op_agree": op_agree,
            "delta0": c["delta0"],
            "delta0_std": c["delta0_std"],
            "n_seeds": c["n_seeds"],
            "delta0_paper": d_paper,
            "delta0_agree": bool(
                abs(c["delta0"] - d_paper) <= canm.VALUE_RTOL * d_paper
            )
            if math.isfinite(d_paper)
            else None,
            "level": c["level"],
            "levels": c["levels"],
            "level_paper": pp.get("level"),
            "level_agree": c["level"] == pp.get("level") if pp.get("level") else None,
            "best_paper": pp.get("best"),
        }
        for pr, sub in cells.items():
            g = sub[(sub["plant"] == p) & (sub["excitation"] == excitation)]
            best, wins = best_method(g)
            suffix = "paper_protocol" if pr == "paper" else "holdout"
            row[f"best_{suffix}"] = best
            row[f"wins_{suffix}"] = json.dumps(wins)
            agree_col = "best_agree" if pr == "paper" else "best_agree_holdout"
            row[agree_col] = None if best is None else best == pp.get("best")
        rows.append(row)
    return pd.DataFrame(rows)


def _u_label(plant: Any, excitation: str) -> str:
    unit = plant.input_units[0]
    if excitation == "step":
        a, b = plant.u_init[0], plant.u_nom[0]
        if a == b:  # no step: the response from the initial state under u_nom
            return f"{b:.4g} {unit} (constant, from x0)"
        return f"{a:.4g} → {b:.4g} {unit}"
    lo, hi = plant.prbs_range
    return f"({lo:.4g} - {hi:.4g}) {unit}"


def _mark(v: Any) -> str:
    return (
        "—"
        if v is None or (isinstance(v, float) and math.isnan(v))
        else ("agree" if v else "disagree")
    )


def table56_wide(t: pd.DataFrame) -> pd.DataFrame:
    """Tables 5/6 for reading: each cell ours / paper and its mark."""
    rows = []
    for _, r in t.iterrows():
        rows.append(
            {
                "Process": PLANT_LABELS.get(r["plant"], r["plant"]),
                "Input ours": r["u_ours"],
                "Input paper": r["u_paper"],
                "Operating point ours / paper": "({}) / ({})".format(
                    ", ".join(f"{v:.4g}" for v in json.loads(r["op_ours"])),
                    ", ".join(f"{v:g}" for v in json.loads(r["op_paper"])),
                ),
                "OP": _mark(r["op_agree"]),
                "Δ0 ours / paper": "{} / {:g}".format(
                    fmt_stat(
                        {
                            "n": r["n_seeds"],
                            "n_ok": r["n_seeds"],
                            "mean": r["delta0"],
                            "std": r["delta0_std"],
                        }
                    ),
                    r["delta0_paper"],
                ),
                "Δ0": _mark(r["delta0_agree"]),
                "Class ours / paper": f"{r['level']} / {r['level_paper']}",
                "Class": _mark(r["level_agree"]),
                "Best ours (paper prot.) / paper": f"{_mlabel(r['best_paper_protocol'])} / {_mlabel(r['best_paper'])}",
                "Best": _mark(r["best_agree"]),
                "Best ours (holdout)": _mlabel(r["best_holdout"]),
                "Best (holdout)": _mark(r["best_agree_holdout"]),
            }
        )
    return pd.DataFrame(rows)


def _mlabel(m: Any) -> str:
    return (
        "—"
        if m is None or (isinstance(m, float) and math.isnan(m))
        else METHOD_LABELS.get(m, m)
    )


# ---------------------------------------------------------------------------- extras


def ksindyc_vs_sindyc(runs: pd.DataFrame) -> pd.DataFrame:
    """kSINDYc against plain SINDYc per plant × excitation × protocol: active terms
    (``model/complexity``), test RMSE and fit time, each over seeds."""
    rows = []
    for pr in ("paper", "holdout"):
        sub = main_runs(runs, pr)
        sub = sub[sub["method"].isin(("ksindyc", "sindyc"))]
        for (p, e), g in sub.groupby(["plant", "excitation"], sort=False):
            row: dict[str, Any] = {"protocol": pr, "plant": p, "excitation": e}
            for m in ("ksindyc", "sindyc"):
                gm = g[g["method"] == m]
                s = seed_stats(gm["test_rmse"], gm["status"])
                row[f"{m}_terms"] = (
                    float(gm["model_complexity"].mean()) if len(gm) else math.nan
                )
                row[f"{m}_terms_std"] = (
                    float(gm["model_complexity"].std(ddof=1)) if len(gm) > 1 else 0.0
                )
                row[f"{m}_rmse"] = s["mean"]
                row[f"{m}_rmse_std"] = s["std"]
                row[f"{m}_n"] = s["n"]
                row[f"{m}_n_bad"] = s["n_diverged"] + s["n_failed"]
                row[f"{m}_fit_s"] = (
                    float(gm["time_fit_s"].mean()) if len(gm) else math.nan
                )
            rows.append(row)
    return _sort(pd.DataFrame(rows)) if rows else pd.DataFrame()


def ablation_runs(runs: pd.DataFrame, axis: str) -> pd.DataFrame:
    """The runs of the ``train_fraction`` or ``noise_snr`` ablation: the (protocol, plant,
    excitation, method) cells that have runs off the default value, with their default
    point, restricted to the seeds the ablation was run with (so the default point is
    compared on the same seeds as the others)."""
    if axis == "train_fraction":
        sub = runs[np.isinf(runs["noise_snr"]) & runs["train_fraction"].notna()]
        default = {pr: default_fraction(runs, pr) for pr in sub["protocol"].unique()}
    else:
        parts = []
        for pr in runs["protocol"].dropna().unique():
            frac = default_fraction(runs, pr)
            sel = runs["protocol"] == pr
            sel &= (
                runs["train_fraction"].isna()
                if math.isnan(frac)
                else np.isclose(runs["train_fraction"].astype(float), frac)
            )
            parts.append(runs[sel])
        sub = pd.concat(parts) if parts else runs.iloc[:0]
        default = dict.fromkeys(sub["protocol"].unique(), math.inf)
    keep = []
    for pr, g in sub.groupby("protocol"):
        d = default[pr]
        vals = g[axis].astype(float)
        is_default = np.isclose(vals, d) | (np.isinf(vals) & math.isinf(d))
        other = g[~is_default]
        if other.empty:
            continue  # no ablation for this protocol
        seeds = set(other["seed"].dropna().tolist())
        cells = set(
            other[["plant", "excitation", "method"]].itertuples(index=False, name=None)
        )
        in_cell = [
            c in cells
            for c in g[["plant", "excitation", "method"]].itertuples(
                index=False, name=None
            )
        ]
        keep.append(
            g[np.asarray(in_cell, dtype=bool) & g["seed"].isin(seeds).to_numpy()]
        )
    return pd.concat(keep) if keep else runs.iloc[:0]


_ABLATION_BY = ["protocol", "plant", "excitation", "method"]


def data_size(runs: pd.DataFrame) -> pd.DataFrame:
    """Test RMSE against the training fraction (noise-free runs), per protocol, plant,
    excitation, method and fraction, on the seeds of the ablation (:func:`ablation_runs`).
    ``n_train`` is the mean number of training samples."""
    sub = ablation_runs(runs, "train_fraction")
    if sub.empty:
        return pd.DataFrame()
    by = [*_ABLATION_BY, "train_fraction"]
    t = _cells(sub, by, "test_rmse")
    n_train = sub.groupby(by)["data_n_train"].mean()
    t["n_train"] = [
        n_train.get(k, math.nan) for k in t[by].itertuples(index=False, name=None)
    ]
    return t.sort_values(by, key=_order_key, kind="stable").reset_index(drop=True)


def noise(runs: pd.DataFrame) -> pd.DataFrame:
    """Test RMSE against the measurement-noise SNR (dB; inf = noise-free) at each
    protocol's default training fraction, on the seeds of the ablation."""
    sub = ablation_runs(runs, "noise_snr")
    if sub.empty:
        return pd.DataFrame()
    by = [*_ABLATION_BY, "noise_snr"]
    t = _cells(sub, by, "test_rmse")
    return t.sort_values(by, key=_order_key, kind="stable").reset_index(drop=True)


def _order_key(s: pd.Series) -> pd.Series:
    if s.name == "plant":
        order = plant_order(s)
        return s.map({p: i for i, p in enumerate(order)})
    if s.name == "method":
        order = method_order(s)
        return s.map({m: i for i, m in enumerate(order)})
    if s.name == "excitation":
        return s.map({"step": 0, "prbs": 1}).fillna(2)
    if s.name == "noise_snr":
        return -s  # noise-free (inf) first, then decreasing SNR
    return s


def timing(runs: pd.DataFrame) -> pd.DataFrame:
    """Fit and simulation time per method (all runs): mean, median, max, total, count."""
    rows = []
    for m, g in runs.groupby("method", sort=False):
        f, s = g["time_fit_s"].astype(float), g["time_simulate_s"].astype(float)
        rows.append(
            {
                "method": m,
                "n_runs": len(g),
                "fit_mean_s": f.mean(),
                "fit_median_s": f.median(),
                "fit_max_s": f.max(),
                "simulate_mean_s": s.mean(),
                "total_s": float(np.nansum(f) + np.nansum(s)),
            }
        )
    t = pd.DataFrame(rows)
    return _sort(t) if len(t) else t


def canm_search(seed: int = 0) -> tuple[pd.DataFrame, pd.DataFrame]:
    """CANM's interpretation search (every reading of Eqs. 2-8, a computation of Δ0, not
    a fit) and its per-cell summary (:func:`nlsysid.canm.search_summary`)."""
    from nlsysid import canm

    full = canm.interpretation_search(seed=seed)
    return full, canm.search_summary(full)


# ---------------------------------------------------------------------------- formatting

_TEX_ESCAPE = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "±": r"$\pm$",
    "Δ": r"$\Delta$",
    "→": r"$\to$",
    "—": "--",
    "°": r"$^\circ$",
    "∞": r"$\infty$",
}


def _tex(s: Any) -> str:
    return "".join(_TEX_ESCAPE.get(ch, ch) for ch in str(s))


def to_latex(frame: pd.DataFrame, caption: str = "", label: str = "") -> str:
    """A booktabs ``table`` of ``frame`` as it is (cells already formatted)."""
    cols = list(frame.columns)
    lines = [
        r"\begin{table}[ht]",
        r"\centering\small",
        rf"\caption{{{_tex(caption)}}}" if caption else "",
        rf"\label{{{label}}}" if label else "",
        r"\begin{tabular}{" + "l" * max(1, len(cols)) + "}",
        r"\toprule",
        " & ".join(_tex(c) for c in cols) + r" \\",
        r"\midrule",
    ]
    lines += [
        " & ".join(_tex(cell_text(v)) for v in row) + r" \\"
        for row in frame.itertuples(index=False)
    ]
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}", ""]
    return "\n".join(line for line in lines if line)


def cell_text(v: Any) -> str:
    """One table cell as text: floats with 4 significant figures, None as a dash."""
    if isinstance(v, bool | np.bool_):
        return str(bool(v))
    if isinstance(v, float | np.floating):
        return fmt_num(float(v))
    if v is None or v is pd.NA:
        return "—"
    return str(v)


def formatted(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` with every cell as text (:func:`cell_text`)."""
    return frame.map(cell_text) if len(frame) else frame


def ablation_wide(t: pd.DataFrame, axis: str, fmt_axis: Any) -> pd.DataFrame:
    """An ablation table for reading: one row per protocol, plant, excitation, method;
    one column per value of ``axis`` with :func:`fmt_stat`."""
    if t is None or t.empty:
        return pd.DataFrame()
    rows = []
    for key, g in t.groupby(["protocol", "plant", "excitation", "method"], sort=False):
        row = dict(zip(["protocol", "plant", "excitation", "method"], key, strict=True))
        row["method"] = METHOD_LABELS.get(row["method"], row["method"])
        for _, r in g.iterrows():
            row[fmt_axis(float(r[axis]))] = fmt_stat(r)
        rows.append(row)
    return pd.DataFrame(rows)
