"""Table 4 under every regime the runs cover: which one brings our test RMSEs closest to
the printed ones, and whether any reproduces the paper's ranking of the methods.

Like the Δ0 interpretation search (:mod:`~nlsysid.replication.search`), this searches a
grid fixed in advance and tunes nothing: the grid is whatever the pipeline's experiments
ran (``conf/experiment/*.yaml``), and every regime in it is listed.

Rules (stated once, used by :func:`regime_table`)
-------------------------------------------------
* **Runs.** SISO plants with the exact model (:func:`.stats.siso_runs`), the methods of
  the paper's Table 4 (kSINDYc, N3ARX, NL2SQ) in its cells (plant × excitation with a
  printed value).
* **Regime.** ``(protocol, noise SNR, training fraction)``. The protocol is the one the
  run was evaluated under, ``paper`` (random 70/30 of one record, Eqs. 29-31) or
  ``holdout`` (a fresh realisation); a ``realistic`` run is a holdout run at its SNR and
  joins that regime (:data:`PROTOCOL_OF`; runs of any other protocol are left out). The record length is the fraction of the record that trains (the
  number of samples differs by plant and is shown beside it).
* **Seeds.** Runs of one seed of one cell (a seed run by two experiments) are averaged
  first; a cell's value is then the mean over its seeds whose free run finished with a
  finite RMSE. A diverged (RMSE = inf) or failed seed is *counted* (``n_diverged``,
  ``n_failed``) and *not scored*; a cell with no finite seed has no score.
* **Score.** Per cell ``|log10(ours / paper)|``; per regime and method the median over
  the cells with a score, and over every scored (cell, method) pair for the row
  ``all methods``. ``median_log10_ratio`` keeps the sign (negative: ours below).
* **Ranking** (against the printed Table 4). *Best in cell*: our best method of a cell
  is the one with the lowest mean over seeds, a diverged or failed seed counting as +inf
  (the report's rule, :func:`.stats.best_method`); the paper's is the lowest printed RMSE
  of the cell (which is the ``best`` column of its Tables 5-6). *Order*: the methods
  sorted by their median RMSE over the cells where all three have a score, ours and the
  paper's over the same cells. A regime **reproduces the paper's ranking** when its best
  method agrees in every cell it ranks and the order is the paper's.
* **Coverage.** A regime covering fewer than the printed cells (e.g. an ablation run on
  the PRBS only) is flagged (``partial``; ``coverage`` says which cells).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from nlsysid.methods import PAPER_METHODS
from nlsysid.replication import paper as _paper
from nlsysid.replication.formatting import markdown
from nlsysid.replication.labels import METHOD_LABELS, method_label, snr_label
from nlsysid.replication.stats import best_method, seed_stats, siso_runs

#: the label of the row that pools the methods of a regime
ALL = "all methods"
#: the columns that define a regime
REGIME_KEYS = ("protocol", "noise_snr", "train_fraction")
#: a run protocol -> the regime protocol it joins (realistic = holdout + noise)
PROTOCOL_OF = {"paper": "paper", "holdout": "holdout", "realistic": "holdout"}
_PROTOCOL_ORDER = {"paper": 0, "holdout": 1}
_CELL = ["plant", "excitation"]
_KEY = [*REGIME_KEYS, *_CELL, "method"]

COLUMNS = [
    "regime",
    *REGIME_KEYS,
    "n_train",
    "run_protocols",
    "method",
    "n_cells",
    "n_scored",
    "coverage",
    "partial",
    "n_runs",
    "n_diverged",
    "n_failed",
    "median_abs_log10_ratio",
    "median_log10_ratio",
    "n_ranked",
    "n_best_match",
    "order_ours",
    "order_paper",
    "order_match",
    "ranking_match",
]

Table4 = Mapping[str, Mapping[str, Mapping[str, float | None]]]


# ---------------------------------------------------------------------------- helpers


def _printed(paper: Table4 | None) -> dict[tuple[str, str, str], float]:
    """``(plant, excitation, method) -> printed RMSE`` for the Table-4 methods."""
    t4 = _paper.tables()["table4"] if paper is None else paper
    return {
        (p, e, m): float(v)
        for e, by_plant in t4.items()
        for p, by_method in by_plant.items()
        for m, v in by_method.items()
        if m in PAPER_METHODS and v is not None
    }


def regime_label(protocol: str, snr: float, fraction: float) -> str:
    """``paper, 30 dB, 70 % of the record``."""
    frac = (
        "fraction —" if math.isnan(fraction) else f"{100 * fraction:g} % of the record"
    )
    return f"{protocol}, {snr_label(float(snr))}, {frac}"


def regime_runs(runs: pd.DataFrame, paper: Table4 | None = None) -> pd.DataFrame:
    """The runs the search reads (see the module docstring): SISO, exact model, Table-4
    methods in printed cells, under a paper or holdout(-like) protocol; ``protocol``
    holds the regime protocol and ``run_protocol`` the one the run was tagged with."""
    if runs.empty:
        return runs.assign(run_protocol=pd.Series(dtype=object))
    printed = _printed(paper)
    sub = siso_runs(runs)
    cells = {(p, e) for p, e, _ in printed}
    keep = sub["method"].isin(PAPER_METHODS) & sub["protocol"].isin(PROTOCOL_OF)
    keep &= pd.Series(
        [c in cells for c in zip(sub["plant"], sub["excitation"], strict=True)],
        index=sub.index,
        dtype=bool,
    )
    sub = sub[keep]
    return sub.assign(
        run_protocol=sub["protocol"],
        protocol=sub["protocol"].map(PROTOCOL_OF),
        noise_snr=sub["noise_snr"].astype(float),
        train_fraction=sub["train_fraction"].astype(float),
    )


def _per_seed(frame: pd.DataFrame) -> pd.DataFrame:
    """One row per (regime, cell, method, seed): the mean of its finite runs; a seed
    without one is ``diverged`` (inf) if a run diverged, else ``failed`` (NaN)."""
    v = frame["test_rmse"].astype(float).to_numpy()
    st = frame["status"].astype(str).to_numpy()
    fail = (st == "failed") | np.isnan(v)
    div = ~fail & ((st == "diverged") | ~np.isfinite(v))
    ok = ~fail & ~div
    r = frame.assign(_v=np.where(ok, v, np.nan), _div=div)
    g = r.groupby([*_KEY, "seed"], dropna=False, sort=False)
    out = g.agg(_v=("_v", "mean"), _div=("_div", "any")).reset_index()
    has = out["_v"].notna().to_numpy()
    out["status"] = np.where(has, "ok", np.where(out["_div"], "diverged", "failed"))
    out["test_rmse"] = np.where(
        has, out["_v"], np.where(out["_div"], math.inf, math.nan)
    )
    return out.drop(columns=["_v", "_div"])


def _cell_scores(seeds: pd.DataFrame, printed: dict) -> pd.DataFrame:
    """Per (regime, cell, method): mean over finite seeds, rank value, printed value and
    ``log10(ours / paper)`` (NaN where the cell has no score)."""
    rows = []
    for key, g in seeds.groupby(_KEY, dropna=False, sort=False):
        s = seed_stats(g["test_rmse"], g["status"])
        pv = printed.get((key[3], key[4], key[5]), math.nan)
        ok = math.isfinite(s["mean"]) and s["mean"] > 0 and pv > 0
        rows.append(
            {
                **dict(zip(_KEY, key, strict=True)),
                "mean": s["mean"],
                "rank_value": s["rank_value"],
                "paper_rmse": pv,
                "log10_ratio": math.log10(s["mean"] / pv) if ok else math.nan,
            }
        )
    cols = [*_KEY, "mean", "rank_value", "paper_rmse", "log10_ratio"]
    return pd.DataFrame(rows, columns=cols)


def _ranking(seeds: pd.DataFrame, cells: pd.DataFrame, printed: dict) -> dict[str, Any]:
    """The ranking check of one regime (module docstring): best in cell and order."""
    n_ranked = n_match = 0
    for (p, e), g in seeds.groupby(_CELL, sort=False):
        if set(g["method"]) != set(PAPER_METHODS):
            continue  # a method without runs here: the cell cannot be ranked
        ours, _ = best_method(g)
        theirs = min(PAPER_METHODS, key=lambda m: printed[(p, e, m)])
        n_ranked += 1
        n_match += int(ours == theirs)
    # the order: medians over the cells where all three methods have a score
    scored = cells[np.isfinite(cells["mean"].to_numpy(dtype=float))]
    n_per_cell = scored.groupby(_CELL, sort=False)["method"].transform("nunique")
    full = scored[n_per_cell == len(PAPER_METHODS)]
    orders = {}
    for col in ("mean", "paper_rmse") if len(full) else ():
        med = full.groupby("method")[col].median()
        ranked = sorted(PAPER_METHODS, key=lambda m: (med[m], m))
        orders[col] = " < ".join(METHOD_LABELS[m] for m in ranked)
    order_ours, order_paper = orders.get("mean", ""), orders.get("paper_rmse", "")
    order_match = bool(order_ours) and order_ours == order_paper
    return {
        "n_ranked": n_ranked,
        "n_best_match": n_match,
        "order_ours": order_ours,
        "order_paper": order_paper,
        "order_match": order_match,
        "ranking_match": bool(n_ranked and n_match == n_ranked and order_match),
    }


def _coverage(cells: set[tuple[str, str]], n_printed: int) -> str:
    """``all 10 cells``, ``PRBS only, 5 of 10 cells`` or ``7 of 10 cells``."""
    n = len(cells)
    if n == n_printed:
        return f"all {n} cells"
    excs = {e for _, e in cells}
    only = f"{'PRBS' if excs == {'prbs'} else next(iter(excs))} only, "
    return f"{only if len(excs) == 1 else ''}{n} of {n_printed} cells"


def _median(v: pd.Series) -> float:
    x = v.to_numpy(dtype=float)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else math.nan


def _n_train(g: pd.DataFrame) -> str:
    if "data_n_train" not in g:
        return "—"
    n = g["data_n_train"].astype(float).dropna()
    if n.empty:
        return "—"
    lo, hi = int(n.min()), int(n.max())
    return f"{lo}" if lo == hi else f"{lo}-{hi}"


# ---------------------------------------------------------------------------- public


def regime_table(runs: pd.DataFrame, paper: Table4 | None = None) -> pd.DataFrame:
    """Table 4 under every regime of the runs: one row per regime × Table-4 method and
    one ``all methods`` row per regime (rules: the module docstring).

    Parameters
    ----------
    runs : pandas.DataFrame
        The tidy runs frame (:func:`.runs.load_runs`; columns ``plant, excitation,
        method, protocol, seed, status, train_fraction, noise_snr, test_rmse`` and,
        optionally, ``data_n_train, mismatch, channels``).
    paper : mapping, optional
        The printed Table 4, ``table4[excitation][plant][method]`` (default: the
        paper's, :func:`.paper.tables`).

    Returns
    -------
    pandas.DataFrame
        Columns :data:`COLUMNS`. ``n_cells`` counts the printed cells the regime has
        runs in, ``n_scored`` those where the method (any method, for ``all methods``:
        scored pairs) has a score; the ranking columns are the regime's, repeated on
        each of its rows.
    """
    printed = _printed(paper)
    n_printed = len({(p, e) for p, e, _ in printed})
    sub = regime_runs(runs, paper)
    if sub.empty:
        return pd.DataFrame(columns=COLUMNS)
    seeds = _per_seed(sub)
    rows = []
    for key, g in sub.groupby(list(REGIME_KEYS), dropna=False, sort=False):
        gs = seeds[_in_regime(seeds, key)]
        cells = _cell_scores(gs, printed)
        covered = set(zip(cells["plant"], cells["excitation"], strict=True))
        head = {
            "regime": regime_label(*key),
            **dict(zip(REGIME_KEYS, key, strict=True)),
            "n_train": _n_train(g),
            "run_protocols": "+".join(sorted(set(g["run_protocol"]))),
            "n_cells": len(covered),
            "coverage": _coverage(covered, n_printed),
            "partial": len(covered) < n_printed,
            **_ranking(gs, cells, printed),
        }
        for m in [*[m for m in PAPER_METHODS if m in set(g["method"])], ALL]:
            gm, cm = (
                (g, cells)
                if m == ALL
                else (g[g["method"] == m], cells[cells["method"] == m])
            )
            st = gm["status"].astype(str)
            rows.append(
                {
                    **head,
                    "method": m,
                    "n_scored": int(cm["log10_ratio"].notna().sum()),
                    "n_runs": len(gm),
                    "n_diverged": int((st == "diverged").sum()),
                    "n_failed": int((st == "failed").sum()),
                    "median_abs_log10_ratio": _median(cm["log10_ratio"].abs()),
                    "median_log10_ratio": _median(cm["log10_ratio"]),
                }
            )
    return _sorted(pd.DataFrame(rows, columns=COLUMNS))


def _in_regime(frame: pd.DataFrame, key: tuple) -> pd.Series:
    sel = pd.Series(True, index=frame.index)
    for col, v in zip(REGIME_KEYS, key, strict=True):
        x = frame[col]
        if isinstance(v, float) and math.isnan(v):
            sel &= x.isna()
        else:
            sel &= x == v
    return sel


def _sorted(t: pd.DataFrame) -> pd.DataFrame:
    order = {m: i for i, m in enumerate([*PAPER_METHODS, ALL])}
    key = {
        "protocol": lambda s: s.map(_PROTOCOL_ORDER).fillna(9),
        "noise_snr": lambda s: -s.astype(float),  # noise-free first
        "train_fraction": lambda s: -s.astype(float).fillna(-1.0),
        "method": lambda s: s.map(order),
    }
    return t.sort_values(
        ["protocol", "noise_snr", "train_fraction", "method"],
        key=lambda s: key[s.name](s),
        kind="stable",
    ).reset_index(drop=True)


def _pick(rows: pd.DataFrame) -> dict[str, Any] | None:
    """The row with the lowest median |log10 ratio| (ties: more cells scored, then the
    table's order), as a dict; None if no row has a score."""
    r = rows[np.isfinite(rows["median_abs_log10_ratio"].to_numpy(dtype=float))]
    if r.empty:
        return None
    r = r.assign(_pos=range(len(r))).sort_values(
        ["median_abs_log10_ratio", "n_scored", "_pos"],
        ascending=[True, False, True],
        kind="stable",
    )
    best = r.iloc[0]
    return {
        k: (best[k].item() if hasattr(best[k], "item") else best[k])
        for k in (
            "regime",
            "median_abs_log10_ratio",
            "median_log10_ratio",
            "n_scored",
            "n_cells",
            "coverage",
            "partial",
        )
    }


def regime_summary(table: pd.DataFrame) -> dict[str, Any]:
    """What the search finds, from :func:`regime_table`.

    Returns
    -------
    dict
        ``n_regimes``; ``best``: per method (and ``all methods``) the regime with the
        lowest median |log10 ratio| (``regime, median_abs_log10_ratio,
        median_log10_ratio, n_scored, n_cells, coverage, partial``; None without a
        score); ``best_full``: the same among the regimes that cover every printed
        cell; ``ranking_matched``: whether any regime reproduces the paper's ranking;
        ``ranking_regimes``: those that do (labels); ``best_in_cell``: per regime
        ``(n_best_match, n_ranked)``.
    """
    if table.empty:
        return {
            "n_regimes": 0,
            "best": {},
            "best_full": {},
            "ranking_matched": False,
            "ranking_regimes": [],
            "best_in_cell": {},
        }
    methods = list(dict.fromkeys(table["method"]))
    full = table[~table["partial"].astype(bool)]
    head = table.drop_duplicates("regime")
    matched = head.loc[head["ranking_match"].astype(bool), "regime"].tolist()
    return {
        "n_regimes": len(head),
        "best": {m: _pick(table[table["method"] == m]) for m in methods},
        "best_full": {m: _pick(full[full["method"] == m]) for m in methods},
        "ranking_matched": bool(matched),
        "ranking_regimes": matched,
        "best_in_cell": {
            r["regime"]: (int(r["n_best_match"]), int(r["n_ranked"]))
            for _, r in head.iterrows()
        },
    }


NO_RANKING = "No regime reproduces the paper's ranking of the methods"


def _best_view(summary: dict[str, Any]) -> pd.DataFrame:
    rows = []
    for m, b in summary["best"].items():
        f = summary["best_full"].get(m)
        rows.append(
            {
                "method": method_label(m) if m != ALL else ALL,
                "best regime": "—" if b is None else b["regime"],
                "median abs log10 ratio": math.nan
                if b is None
                else b["median_abs_log10_ratio"],
                "median log10 ratio": math.nan
                if b is None
                else b["median_log10_ratio"],
                "cells scored": "—" if b is None else f"{b['n_scored']}",
                "coverage": "—" if b is None else b["coverage"],
                "best regime over all cells": "—" if f is None else f["regime"],
                "its median abs log10 ratio": math.nan
                if f is None
                else f["median_abs_log10_ratio"],
            }
        )
    return pd.DataFrame(rows)


def _text(v: Any) -> str:
    """A text cell that may have come back from a CSV as NaN or a number."""
    if v is None or (isinstance(v, float) and math.isnan(v)) or v == "":
        return "—"
    return str(v)


def regime_wide(table: pd.DataFrame) -> pd.DataFrame:
    """One row per regime for reading (the Markdown and LaTeX of the written table):
    its record length, coverage, runs, median |log10 ratio| per method and overall, and
    the ranking check."""
    rows = []
    for reg, g in table.groupby("regime", sort=False):
        r0 = g.iloc[0]
        med = dict(zip(g["method"], g["median_abs_log10_ratio"], strict=True))
        row: dict[str, Any] = {
            "regime": reg,
            "samples": _text(r0["n_train"]),
            "cells": r0["coverage"],
            "runs (div./failed)": f"{int(g.loc[g['method'] == ALL, 'n_runs'].sum())}"
            f" ({int(g.loc[g['method'] == ALL, 'n_diverged'].sum())}"
            f"/{int(g.loc[g['method'] == ALL, 'n_failed'].sum())})",
        }
        for m in (*PAPER_METHODS, ALL):
            row[method_label(m) if m != ALL else ALL] = med.get(m, math.nan)
        row["best in cell"] = f"{int(r0['n_best_match'])} of {int(r0['n_ranked'])}"
        row["order ours"] = _text(r0["order_ours"])
        row["order paper"] = _text(r0["order_paper"])
        row["ranking"] = "reproduced" if r0["ranking_match"] else "not reproduced"
        rows.append(row)
    return pd.DataFrame(rows)


def regime_section(table: pd.DataFrame) -> str:
    """REPORT.md's regime-search section (Markdown, no heading): the best regime per
    method and overall, every regime's median |log10 ratio| per method with its ranking
    check, and a plain sentence on whether any regime reproduces the paper's ranking."""
    if table.empty:
        return "_No runs for the regime search._\n"
    s = regime_summary(table)
    n_partial = int(table.drop_duplicates("regime")["partial"].astype(bool).sum())
    parts = [
        f"{s['n_regimes']} regimes (protocol × noise SNR × training fraction) of the "
        "tracked runs, each against the printed Table 4: per method the median over "
        "the printed cells of |log10(ours / paper)| (our value: the mean over the "
        "seeds that finished; diverged and failed seeds are counted, not scored; "
        "log10 ratio < 0: ours below the paper's). "
        + (
            f"{n_partial} of them cover only part of the printed cells (column "
            "_cells_); the last column of the first table gives the best regime "
            "among those that cover every cell.\n"
            if n_partial
            else "Every regime covers every printed cell.\n"
        ),
        markdown(_best_view(s)),
        "The ranking of the methods (Table 4): a regime reproduces it when our best "
        "method (lowest mean RMSE, a diverged or failed seed counting as +inf) is the "
        "paper's in every cell it ranks, and the methods' order by median RMSE over "
        "the cells where all three have a score is the paper's over the same cells.\n",
        markdown(regime_wide(table)),
    ]
    if s["ranking_matched"]:
        parts.append(
            "The paper's ranking of the methods is reproduced in: "
            + "; ".join(s["ranking_regimes"])
            + ".\n"
        )
    else:
        top = max(s["best_in_cell"].items(), key=lambda kv: (kv[1][0], -kv[1][1]))
        parts.append(
            f"{NO_RANKING} (at most {top[1][0]} of {top[1][1]} cells' best method "
            f"agree, in {top[0]}).\n"
        )
    return "\n".join(parts)
