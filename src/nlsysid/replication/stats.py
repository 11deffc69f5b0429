"""Seed statistics of the runs frame: which runs a table reads, and how seeds are pooled.

Aggregation rules (stated once, used by every table and by the claims)
----------------------------------------------------------------------
* A cell (plant, excitation, method, protocol[, fraction, SNR]) pools its seeds.
* A protocol's main runs (Tables 4-6, the claims) are its runs at its default SNR
  (noise-free; the realistic protocol: its most frequent SNR) and its default training
  fraction (the most frequent one there).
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

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from nlsysid.methods import PAPER_METHODS
from nlsysid.replication.labels import NOISY_PROTOCOLS


def is_mimo(runs: pd.DataFrame) -> pd.Series:
    """Per run, whether it is a MIMO plant's: its ``channels`` cell holds per-output
    metrics or Δ0 pairs (:func:`.runs.channels_of`; a store without the column is SISO)."""
    if "channels" not in runs:
        return pd.Series(False, index=runs.index)
    return runs["channels"].map(lambda v: isinstance(v, str) and v != "")


def siso_runs(runs: pd.DataFrame) -> pd.DataFrame:
    """The runs of SISO plants with the exact model: the paper's tables, figures and
    claims are defined on one input and one output and on NL2SQ given the plant's
    equations; MIMO runs (:mod:`.mimo`) and grey-box mismatch runs (:mod:`.mismatch`) have
    their own sections."""
    if runs.empty:
        return runs
    keep = ~is_mimo(runs)
    if "mismatch" in runs:
        keep &= runs["mismatch"].fillna("").astype(str) == ""
    return runs[keep]


def _at_snr(runs: pd.DataFrame, snr: float) -> pd.Series:
    """Per run, whether it was measured at ``snr`` (dB; inf: noise-free)."""
    v = runs["noise_snr"].astype(float)
    return (np.isinf(v) & (v > 0)) if math.isinf(snr) else np.isclose(v, snr)


def default_snr(runs: pd.DataFrame, protocol: str) -> float:
    """The SNR (dB; inf: noise-free) of a protocol's main runs: noise-free, except for a
    protocol with its own noise (:data:`~.labels.NOISY_PROTOCOLS`), whose main runs are
    at its most frequent SNR (ties: the highest; NaN without runs), as
    :func:`default_fraction` picks the training fraction."""
    if protocol not in NOISY_PROTOCOLS:
        return math.inf
    runs = siso_runs(runs)
    v = runs.loc[runs["protocol"] == protocol, "noise_snr"].astype(float).dropna()
    if v.empty:
        return math.nan
    counts = v.value_counts()
    return float(max(counts[counts == counts.max()].index))


def default_fraction(runs: pd.DataFrame, protocol: str) -> float:
    """The training fraction of a protocol's main runs: the most frequent one among its
    runs at its :func:`default_snr` (the data-size ablation adds the others)."""
    runs = siso_runs(runs)
    snr = default_snr(runs, protocol)
    if math.isnan(snr):
        return math.nan
    sub = runs[(runs["protocol"] == protocol) & _at_snr(runs, snr)]
    if sub.empty:
        return math.nan
    fr = sub["train_fraction"].fillna(-1.0)
    v = float(fr.value_counts().idxmax())
    return math.nan if v == -1.0 else v


def main_runs(runs: pd.DataFrame, protocol: str) -> pd.DataFrame:
    """Runs of SISO plants under ``protocol`` at its :func:`default_snr` (noise-free for
    paper and holdout) and its default training fraction (Tables 4-6, the claims)."""
    snr = default_snr(runs, protocol)
    frac = default_fraction(runs, protocol)
    runs = siso_runs(runs)
    if math.isnan(snr):
        return runs.iloc[:0]
    sel = (runs["protocol"] == protocol) & _at_snr(runs, snr)
    if math.isnan(frac):
        sel &= runs["train_fraction"].isna()
    else:
        sel &= np.isclose(runs["train_fraction"].astype(float), frac)
    return runs[sel]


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
    # sorted: the runs come back in the order the jobs finished, and a sum's last bit
    # depends on its order
    fin = np.sort(v[~failed & ~diverged])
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
    """``v`` with ``digits`` significant figures; a dash for None or NaN."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    return f"{v:.{digits}g}"


def cell_stats(frame: pd.DataFrame, by: list[str], value: str) -> pd.DataFrame:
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
