"""The replication's tables from the tidy runs frame (pandas in, pandas out).

Table 4 (test RMSE), Tables 5-6 (Δ0, class, operating point and best method beside the
printed values), the comparison of kSINDYc with plain SINDYc, the data-size and noise
ablations and the job times. Nothing here fits a model or reads a store: the only
computation besides aggregation (:mod:`~nlsysid.replication.stats`) is CANM's Δ0 and
operating point (:mod:`nlsysid.canm`, a pure function of the plant) where the runs lack
them.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from nlsysid import canm
from nlsysid import plants as _plants
from nlsysid.methods import PAPER_METHODS
from nlsysid.plants import PAPER_PLANTS
from nlsysid.replication import paper
from nlsysid.replication.agreement import (
    delta0_agrees,
    operating_point_agrees,
    same_best,
    same_class,
)
from nlsysid.replication.labels import (
    EXCITATION_LABELS,
    METHOD_LABELS,
    NOISY_PROTOCOLS,
    PLANT_LABELS,
    PROTOCOLS,
    method_label,
    method_order,
    plant_order,
    protocol_key,
    protocol_suffix,
    protocol_title,
)
from nlsysid.replication.stats import (
    best_method,
    cell_stats,
    default_fraction,
    fmt_num,
    fmt_stat,
    main_runs,
    seed_stats,
    siso_runs,
)
from nlsysid.signals import PRBS, Step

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
    t = cell_stats(sub, ["plant", "excitation", "method"], "test_rmse")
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


def table56(
    runs: pd.DataFrame, canm_frame: pd.DataFrame, excitation: str
) -> pd.DataFrame:
    """Table 5 (``step``) or Table 6 (``prbs``): ours beside the paper's, cell by cell.

    Columns ``plant, u_paper, op_ours, op_paper, op_agree, delta0, delta0_std, n_seeds,
    delta0_paper, delta0_agree, level, levels, level_paper, level_agree, best_paper`` and
    per protocol of :data:`~.labels.PROTOCOLS` ``best_<p>, wins_<p>, best_agree<s>``
    (``<p>``: :func:`~.labels.protocol_key`, ``paper_protocol, holdout, realistic``;
    ``<s>``: :func:`~.labels.protocol_suffix`, ``best_agree, best_agree_holdout ...``).
    ``*_agree`` are True/False, or None where our side is missing.
    """
    printed = paper.tables()["table5" if excitation == "step" else "table6"]
    cells = {pr: main_runs(runs, pr) for pr in PROTOCOLS}
    rows = []
    for _, c in canm_frame[canm_frame["excitation"] == excitation].iterrows():
        p = c["plant"]
        pp = printed.get(p, {})
        x_op = json.loads(c["x_op"])
        op_paper = [float(v) for v in pp.get("operating_point", [])]
        idx = _paper_state_indices(len(x_op), len(op_paper))
        op_ours = [x_op[i] for i in idx]
        d_paper = float(pp["delta0"]) if "delta0" in pp else math.nan
        row = {
            "plant": p,
            "u_paper": pp.get("u"),
            "u_ours": _u_label(_plants.get(p), excitation),
            "op_ours": json.dumps([round(v, 6) for v in op_ours]),
            "op_paper": json.dumps(op_paper),
            "op_agree": operating_point_agrees(op_ours, op_paper),
            "delta0": c["delta0"],
            "delta0_std": c["delta0_std"],
            "n_seeds": c["n_seeds"],
            "delta0_paper": d_paper,
            "delta0_agree": delta0_agrees(c["delta0"], d_paper),
            "level": c["level"],
            "levels": c["levels"],
            "level_paper": pp.get("level"),
            "level_agree": same_class(c["level"], pp.get("level")),
            "best_paper": pp.get("best"),
        }
        for pr, sub in cells.items():
            g = sub[(sub["plant"] == p) & (sub["excitation"] == excitation)]
            best, wins = best_method(g)
            row[f"best_{protocol_key(pr)}"] = best
            row[f"wins_{protocol_key(pr)}"] = json.dumps(wins)
            row[f"best_agree{protocol_suffix(pr)}"] = same_best(best, pp.get("best"))
        rows.append(row)
    return pd.DataFrame(rows)


def _u_label(plant: Any, excitation: str) -> str:
    """The input column of Tables 5-6; one entry per input (``L: ...; V: ...``) for a
    plant with several."""
    labels = []
    for j in range(plant.n_inputs):
        unit = plant.input_units[j]
        if excitation == "step":
            a, b = plant.u_init[j], plant.u_nom[j]
            if a == b:  # no step: the response from the initial state under u_nom
                text = f"{b:.4g} {unit} (constant, from x0)"
            else:
                text = f"{a:.4g} → {b:.4g} {unit}"
        else:
            lo, hi = plant.prbs_range_of(j)
            text = f"({lo:.4g} - {hi:.4g}) {unit}"
        labels.append(text)
    if len(labels) == 1:
        return labels[0]
    return "; ".join(
        f"{n}: {x}" for n, x in zip(plant.input_names, labels, strict=True)
    )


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
        others = {}  # the best method under every protocol besides the paper's
        for pr in (pr for pr in PROTOCOLS if pr != "paper"):
            title = protocol_title(pr)
            others[f"Best ours ({title})"] = method_label(
                r.get(f"best_{protocol_key(pr)}")
            )
            others[f"Best ({title})"] = _mark(r.get(f"best_agree{protocol_suffix(pr)}"))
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
                "Best ours (paper prot.) / paper": f"{method_label(r['best_paper_protocol'])} / {method_label(r['best_paper'])}",
                "Best": _mark(r["best_agree"]),
                **others,
            }
        )
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------- extras


def ksindyc_vs_sindyc(runs: pd.DataFrame) -> pd.DataFrame:
    """kSINDYc against plain SINDYc per plant × excitation × protocol: active terms
    (``model/complexity``), test RMSE and fit time, each over seeds."""
    rows = []
    for pr in PROTOCOLS:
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
    runs = siso_runs(runs)
    if axis == "train_fraction":
        sub = runs[np.isinf(runs["noise_snr"]) & runs["train_fraction"].notna()]
        default = {pr: default_fraction(runs, pr) for pr in sub["protocol"].unique()}
    else:
        parts = []
        # a protocol with its own noise is measured at one SNR by definition: no ablation
        for pr in runs["protocol"].dropna().unique():
            if pr in NOISY_PROTOCOLS:
                continue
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
    t = cell_stats(sub, by, "test_rmse")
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
    t = cell_stats(sub, by, "test_rmse")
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


def fraction_label(f: float) -> str:
    """A training fraction as a column name of the data-size table."""
    return f"{f:g}"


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
