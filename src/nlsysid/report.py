"""Verdicts on the paper's claims and ``replication/REPORT.md``, from the written tables.

Input is the folder of tables ``nlsysid-replicate tables`` writes (``runs.csv``,
``table4*.csv``, ``table5.csv``, ``table6.csv``, ``canm_cells.csv``, the extras), the
paper's printed numbers (:mod:`nlsysid.paper`), ``replication/deviations.yaml`` and, when
present, the Cascaded Tanks study's JSON. Nothing here fits or tunes anything.

Every verdict is one of :data:`VERDICTS` and is given twice, under the paper protocol
(random 70/30 of one record, paper Eqs. 29-31) and under the holdout protocol (a fresh
excitation), each by the explicit rule printed beside it. The thresholds are fixed here,
before any run, and never adjusted toward the paper:

* :data:`FIT_OK` - a model "mimics" / is "acceptable" / "satisfactory" / "accurate" when
  its mean test fit % over the seeds is at least 90 (NRMSE ≤ 0.1); a diverged or failed
  seed counts as fit = -inf, so the mean is then -inf.
* Δ0 agrees when within ``canm.VALUE_RTOL`` (10 %) of the printed value; an operating
  point when every printed coordinate is within ``replicate.OP_RTOL`` (1 %) of ours.
* "Every" claims must hold in every cell; "more/less data" claims (comparisons of data
  needs) in a majority of plants.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from nlsysid import paper
from nlsysid import replicate as R
from nlsysid.methods import PAPER_METHODS
from nlsysid.plants import PAPER_PLANTS

VERDICTS = ("replicated", "not replicated", "not testable")
#: fit % at or above which a model is "accurate" (mimics the plant)
FIT_OK = 90.0
PROTOCOLS = ("paper", "holdout")
#: the paper's map from the class of nonlinearity to the method (§4.2, Tables 5-6)
CLASS_TO_METHOD = {"mild": "n3arx", "medium": "nl2sq", "high": "ksindyc"}


@dataclass
class Verdict:
    """One claim judged under both protocols."""

    claim: str
    source: str
    rule: str
    verdicts: dict[str, str] = field(default_factory=dict)
    why: dict[str, str] = field(default_factory=dict)
    evidence: pd.DataFrame | None = None
    note: str = ""


# ---------------------------------------------------------------------------- inputs


@dataclass
class Inputs:
    """The written tables a report is built from."""

    runs: pd.DataFrame
    table4: dict[str, pd.DataFrame]
    table56: dict[str, pd.DataFrame]
    canm_cells: pd.DataFrame
    extras: dict[str, pd.DataFrame]
    figures: list[Path]
    tables_dir: Path


def _yes_no(flag: bool | None) -> str:
    """A claim's per-cell evidence: "yes", "no", or "—" where nothing decides it."""
    return "—" if flag is None else ("yes" if flag else "no")


def _read(path: Path) -> pd.DataFrame:
    if not path.is_file() or path.stat().st_size == 0:
        return pd.DataFrame()
    try:
        return pd.read_csv(path)
    except pd.errors.EmptyDataError:
        return pd.DataFrame()


def read_inputs(out: Path) -> Inputs:
    """Read ``out/tables/*.csv`` and list ``out/figures/*.png``."""
    td = out / "tables"
    runs = _read(td / "runs.csv")
    if len(runs):
        runs["noise_snr"] = runs["noise_snr"].astype(float)
        runs["seed"] = pd.to_numeric(runs["seed"], errors="coerce")
    extras = {
        k: _read(td / f"{k}.csv")
        for k in ("ksindyc_vs_sindyc", "data_size", "noise", "timing", "canm_search")
    }
    return Inputs(
        runs=runs,
        table4={
            pr: _read(td / f"table4{'' if pr == 'paper' else '_' + pr}.csv")
            for pr in PROTOCOLS
        },
        table56={"step": _read(td / "table5.csv"), "prbs": _read(td / "table6.csv")},
        canm_cells=_read(td / "canm_cells.csv"),
        extras=extras,
        figures=sorted((out / "figures").glob("*.png")),
        tables_dir=td,
    )


# ---------------------------------------------------------------------------- cell numbers


def _fit_mean(g: pd.DataFrame) -> float:
    """Mean test fit % over seeds; a diverged or failed seed counts as -inf."""
    if g.empty:
        return math.nan
    v = g["test_fit_percent"].to_numpy(dtype=float)
    bad = (g["status"] != "ok").to_numpy() | ~np.isfinite(v)
    return -math.inf if bad.any() else float(v.mean())


def cell_table(runs: pd.DataFrame, protocol: str) -> pd.DataFrame:
    """Per plant × excitation × method of ``protocol``'s main runs: RMSE stats, mean fit
    %, fit time, active terms, over seeds."""
    sub = R.main_runs(runs, protocol) if len(runs) else runs
    rows = []
    if sub is None or sub.empty:
        return pd.DataFrame(
            columns=["plant", "excitation", "method", "fit", "fit_s", "terms", "rmse"]
        )
    for (p, e, m), g in sub.groupby(["plant", "excitation", "method"], sort=False):
        s = R.seed_stats(g["test_rmse"], g["status"])
        fits = g["test_fit_percent"].to_numpy(dtype=float)
        rows.append(
            {
                "plant": p,
                "excitation": e,
                "method": m,
                "n": s["n"],
                "rmse": s["rank_value"],
                "rmse_text": R.fmt_stat(s),
                "fit": _fit_mean(g),
                "fit_std": float(np.std(fits, ddof=1))
                if len(fits) > 1 and np.isfinite(fits).all()
                else 0.0,
                "fit_s": float(g["time_fit_s"].mean()),
                "fit_s_std": float(g["time_fit_s"].std(ddof=1)) if len(g) > 1 else 0.0,
                "terms": float(g["model_complexity"].mean()),
                "terms_std": float(g["model_complexity"].std(ddof=1))
                if len(g) > 1
                else 0.0,
            }
        )
    return pd.DataFrame(rows)


def _get(ct: pd.DataFrame, p: str, e: str, m: str) -> pd.Series | None:
    g = ct[(ct["plant"] == p) & (ct["excitation"] == e) & (ct["method"] == m)]
    return None if g.empty else g.iloc[0]


def _fmt_fit(r: pd.Series | None) -> str:
    if r is None:
        return "—"
    if not math.isfinite(r["fit"]):
        return "diverged/failed seed"
    return f"{r['fit']:.4g} ± {r['fit_std']:.2g}" if r["n"] > 1 else f"{r['fit']:.4g}"


def _fmt_terms(r: pd.Series | None) -> str:
    if r is None:
        return "—"
    return (
        f"{r['terms']:.3g} ± {r['terms_std']:.2g}"
        if r["n"] > 1
        else f"{r['terms']:.3g}"
    )


def _fmt_time(r: pd.Series | None) -> str:
    if r is None:
        return "—"
    return (
        f"{r['fit_s']:.3g} ± {r['fit_s_std']:.2g} s"
        if r["n"] > 1
        else f"{r['fit_s']:.3g} s"
    )


def _all_or_none(
    flags: Sequence[bool | None], n_needed: int | None = None
) -> tuple[str, str]:
    """The verdict of a claim over its cells (``None``: a cell without runs).

    Universal claims (``n_needed`` None): *not replicated* as soon as one known cell
    fails; *replicated* only when every cell is known and holds; otherwise (all known
    cells hold, some unknown) *not testable*. Majority claims (``n_needed`` given): judged
    on the known cells.
    """
    known = [f for f in flags if f is not None]
    if not known:
        return "not testable", "no tracked runs for the cells this claim needs"
    k = sum(bool(f) for f in known)
    missing = len(flags) - len(known)
    extra = f"; {missing} cell(s) without runs" if missing else ""
    if n_needed is None:
        text = f"holds in {k} of {len(known)} cells with runs (needed: all {len(flags)}){extra}"
        if k < len(known):
            return "not replicated", text
        return ("not testable" if missing else "replicated"), text
    text = f"holds in {k} of {len(known)} cells with runs (needed: {n_needed}){extra}"
    return ("replicated" if k >= n_needed else "not replicated"), text


def _plants_excs(ct: pd.DataFrame) -> list[tuple[str, str]]:
    """The cells a claim ranges over: the paper's five plants (whether or not they have
    runs) and any other tracked plant, under both excitations."""
    plants = R.plant_order({*PAPER_PLANTS, *ct["plant"]})
    return [(p, e) for p in plants for e in ("step", "prbs")]


def _classes(inp: Inputs) -> dict[tuple[str, str], str]:
    c = inp.canm_cells
    return {} if c.empty else {(r.plant, r.excitation): r.level for r in c.itertuples()}


# ---------------------------------------------------------------------------- claims


def _per_protocol(
    inp: Inputs, judge: Callable[[pd.DataFrame, str], tuple[str, str, pd.DataFrame]]
) -> tuple[dict[str, str], dict[str, str], pd.DataFrame | None]:
    verdicts, why, frames = {}, {}, []
    for pr in PROTOCOLS:
        ct = cell_table(inp.runs, pr)
        if ct.empty:
            verdicts[pr], why[pr] = (
                "not testable",
                f"no tracked runs under the {pr} protocol",
            )
            continue
        v, w, ev = judge(ct, pr)
        verdicts[pr], why[pr] = v, w
        if ev is not None and len(ev):
            frames.append(ev.assign(protocol=pr))
    ev = pd.concat(frames, ignore_index=True) if frames else None
    if ev is not None:
        ev = ev[["protocol", *[c for c in ev.columns if c != "protocol"]]]
    return verdicts, why, ev


def claim_class_invariance(inp: Inputs) -> Verdict:
    rule = (
        "For every plant, the Eq. 8 class of our mean Δ0 (over seeds) under the step equals "
        "the class under the PRBS. Δ0 is computed from the plant and the excitation alone, "
        "so the verdict is the same under both protocols."
    )
    c = inp.canm_cells
    v = Verdict(
        "The class of nonlinearity does not change with the excitation", "§4.2", rule
    )
    if c.empty:
        v.verdicts = dict.fromkeys(PROTOCOLS, "not testable")
        v.why = dict.fromkeys(PROTOCOLS, "no Δ0 table")
        return v
    rows, flags = [], []
    for p in R.plant_order(c["plant"]):
        s = c[(c["plant"] == p) & (c["excitation"] == "step")]
        q = c[(c["plant"] == p) & (c["excitation"] == "prbs")]
        if s.empty or q.empty:
            flags.append(None)
            continue
        s, q = s.iloc[0], q.iloc[0]
        flags.append(s["level"] == q["level"])
        rows.append(
            {
                "plant": p,
                "Δ0 step": _fmt_d0(s),
                "class step (per seed)": f"{s['level']} ({s['levels']})",
                "Δ0 PRBS": _fmt_d0(q),
                "class PRBS (per seed)": f"{q['level']} ({q['levels']})",
                "same class": "yes" if flags[-1] else "no",
            }
        )
    verdict, why = _all_or_none(flags)
    v.verdicts = dict.fromkeys(PROTOCOLS, verdict)
    v.why = dict.fromkeys(PROTOCOLS, why)
    v.evidence = pd.DataFrame(rows)
    return v


def _fmt_d0(r: pd.Series) -> str:
    n = int(r["n_seeds"])
    return (
        f"{r['delta0']:.4g} ± {r['delta0_std']:.2g} (n={n})"
        if n > 1
        else f"{r['delta0']:.4g}"
    )


def claim_ksindyc_high(inp: Inputs) -> Verdict:
    classes = _classes(inp)
    paper_high = {
        p for p, r in paper.tables()["table5"].items() if r["level"] == "high"
    }
    rule = (
        "On every plant the paper classes highly nonlinear (HE) and every plant × excitation "
        "we class high, kSINDYc has the lowest mean test RMSE of kSINDYc, N3ARX and NL2SQ "
        "(rank value: a diverged or failed seed counts as inf)."
    )
    v = Verdict(
        "kSINDYc is the best method for highly nonlinear plants",
        "§4.2, Remark 3, Tables 5-6",
        rule,
    )

    def judge(ct: pd.DataFrame, pr: str) -> tuple[str, str, pd.DataFrame]:
        cells = [
            (p, e)
            for p, e in _plants_excs(ct)
            if p in paper_high or classes.get((p, e)) == "high"
        ]
        rows, flags = [], []
        for p, e in cells:
            g = ct[
                (ct["plant"] == p)
                & (ct["excitation"] == e)
                & ct["method"].isin(PAPER_METHODS)
            ]
            best = _best(g)
            flags.append(None if best is None else best == "ksindyc")
            rows.append(
                {
                    "plant": p,
                    "excitation": e,
                    "our class": classes.get((p, e), "—"),
                    **_rmse_cols(g),
                    "best": R.METHOD_LABELS.get(best, best),
                }
            )
        verdict, why = _all_or_none(flags)
        return verdict, why, pd.DataFrame(rows)

    v.verdicts, v.why, v.evidence = _per_protocol(inp, judge)
    return v


def _best(g: pd.DataFrame) -> str | None:
    if g.empty:
        return None
    g = g.assign(_m=g["rmse"].fillna(np.inf))
    return str(g.sort_values(["_m", "method"]).iloc[0]["method"])


def _rmse_cols(g: pd.DataFrame) -> dict[str, str]:
    out = {}
    for m in PAPER_METHODS:
        r = g[g["method"] == m]
        out[f"{R.METHOD_LABELS[m]} RMSE"] = r["rmse_text"].iloc[0] if len(r) else "—"
    return out


def _fit_claim(
    inp: Inputs,
    name: str,
    source: str,
    method: str,
    cells: Callable[[pd.DataFrame], list[tuple[str, str]]],
    holds: Callable[[float], bool],
    rule: str,
) -> Verdict:
    v = Verdict(name, source, rule)

    def judge(ct: pd.DataFrame, pr: str) -> tuple[str, str, pd.DataFrame]:
        rows, flags = [], []
        for p, e in cells(ct):
            r = _get(ct, p, e, method)
            flags.append(None if r is None or math.isnan(r["fit"]) else holds(r["fit"]))
            rows.append(
                {
                    "plant": p,
                    "excitation": e,
                    f"{R.METHOD_LABELS[method]} fit %": _fmt_fit(r),
                    f"{R.METHOD_LABELS[method]} RMSE": "—"
                    if r is None
                    else r["rmse_text"],
                    "holds": _yes_no(flags[-1]),
                }
            )
        verdict, why = _all_or_none(flags)
        return verdict, why, pd.DataFrame(rows)

    v.verdicts, v.why, v.evidence = _per_protocol(inp, judge)
    return v


def claim_n3arx_cstr_he(inp: Inputs) -> Verdict:
    return _fit_claim(
        inp,
        "N3ARX does not mimic the CSTR and the heat exchanger",
        "§4.2",
        "n3arx",
        lambda ct: [
            (p, e) for p in ("cstr", "heat_exchanger") for e in ("step", "prbs")
        ],
        lambda f: f < FIT_OK,
        f"In each of the four cells (CSTR, HE × step, PRBS) N3ARX's mean test fit % is below {FIT_OK:g} (it does not mimic the plant).",
    )


def claim_remark1_step(inp: Inputs) -> Verdict:
    return _fit_claim(
        inp,
        "Remark 1: N3ARX does not meet the acceptable limit at u_nom",
        "Remark 1",
        "n3arx",
        lambda ct: [(p, e) for p, e in _plants_excs(ct) if e == "step"],
        lambda f: f < FIT_OK,
        f"On every plant N3ARX's mean step test fit % is below {FIT_OK:g}.",
    )


def claim_remark1_prbs(inp: Inputs) -> Verdict:
    return _fit_claim(
        inp,
        "Remark 1 / §4.2: N3ARX predicts the PRBS response of all the examples with an acceptable RMSE",
        "Remark 1, §4.2",
        "n3arx",
        lambda ct: [(p, e) for p, e in _plants_excs(ct) if e == "prbs"],
        lambda f: f >= FIT_OK,
        f"On every plant N3ARX's mean PRBS test fit % is at least {FIT_OK:g}.",
    )


def claim_remark2_nl2sq(inp: Inputs) -> Verdict:
    classes = _classes(inp)
    return _fit_claim(
        inp,
        "Remark 2: NL2SQ is satisfactory for mild and medium nonlinear systems",
        "Remark 2",
        "nl2sq",
        lambda ct: [
            (p, e)
            for p, e in _plants_excs(ct)
            if classes.get((p, e)) in ("mild", "medium")
        ],
        lambda f: f >= FIT_OK,
        f"In every plant × excitation cell our CANM classes mild or medium, NL2SQ's mean test fit % is at least {FIT_OK:g}.",
    )


def _time_claim(
    inp: Inputs, name: str, source: str, method: str, fastest: bool, rule: str
) -> Verdict:
    v = Verdict(name, source, rule)

    def judge(ct: pd.DataFrame, pr: str) -> tuple[str, str, pd.DataFrame]:
        rows, flags = [], []
        for p, e in _plants_excs(ct):
            rs = {m: _get(ct, p, e, m) for m in PAPER_METHODS}
            if any(r is None for r in rs.values()):
                flags.append(None)
            else:
                t = {m: r["fit_s"] for m, r in rs.items()}
                others = [t[m] for m in t if m != method]
                flags.append(
                    t[method] < min(others) if fastest else t[method] > max(others)
                )
            rows.append(
                {
                    "plant": p,
                    "excitation": e,
                    **{
                        f"{R.METHOD_LABELS[m]} fit time": _fmt_time(r)
                        for m, r in rs.items()
                    },
                    "holds": _yes_no(flags[-1]),
                }
            )
        verdict, why = _all_or_none(flags)
        return (
            verdict,
            why
            + " (our Python implementations on this machine, not the paper's MATLAB)",
            pd.DataFrame(rows),
        )

    v.verdicts, v.why, v.evidence = _per_protocol(inp, judge)
    return v


def claim_remark1_time(inp: Inputs) -> Verdict:
    return _time_claim(
        inp,
        "Remark 1: N3ARX has the longest computation time",
        "Remark 1, §4.2",
        "n3arx",
        False,
        "In every plant × excitation cell N3ARX's mean fit time exceeds kSINDYc's and NL2SQ's.",
    )


def claim_remark3_time(inp: Inputs) -> Verdict:
    return _time_claim(
        inp,
        "Remark 3: kSINDYc is computationally attractive",
        "Remark 3, Table 2",
        "ksindyc",
        True,
        "In every plant × excitation cell kSINDYc's mean fit time is below NL2SQ's and N3ARX's.",
    )


def claim_fewer_terms(inp: Inputs) -> Verdict:
    rule = "In every plant × excitation cell kSINDYc's mean number of active terms (model/complexity) is below plain SINDYc's."
    v = Verdict(
        "kSINDYc needs fewer terms than SINDYc", "§3.1, §4.1, Table 2, Remark 3", rule
    )

    def judge(ct: pd.DataFrame, pr: str) -> tuple[str, str, pd.DataFrame]:
        rows, flags = [], []
        for p, e in _plants_excs(ct):
            k, s = _get(ct, p, e, "ksindyc"), _get(ct, p, e, "sindyc")
            flags.append(
                None if k is None or s is None else bool(k["terms"] < s["terms"])
            )
            rows.append(
                {
                    "plant": p,
                    "excitation": e,
                    "kSINDYc terms": _fmt_terms(k),
                    "SINDYc terms": _fmt_terms(s),
                    "kSINDYc RMSE": "—" if k is None else k["rmse_text"],
                    "SINDYc RMSE": "—" if s is None else s["rmse_text"],
                    "holds": _yes_no(flags[-1]),
                }
            )
        verdict, why = _all_or_none(flags)
        return verdict, why, pd.DataFrame(rows)

    v.verdicts, v.why, v.evidence = _per_protocol(inp, judge)
    return v


def claim_class_map(inp: Inputs) -> Verdict:
    classes = _classes(inp)
    rule = (
        "In every plant × excitation cell our best method (lowest mean test RMSE of the three) "
        "is the one the paper's map assigns to our CANM class: mild → N3ARX, medium → NL2SQ, "
        "high → kSINDYc."
    )
    v = Verdict(
        "The class → method map (mild: N3ARX, medium: NL2SQ, high: kSINDYc)",
        "§4.2, Tables 5-6",
        rule,
    )

    def judge(ct: pd.DataFrame, pr: str) -> tuple[str, str, pd.DataFrame]:
        rows, flags = [], []
        for p, e in _plants_excs(ct):
            g = ct[
                (ct["plant"] == p)
                & (ct["excitation"] == e)
                & ct["method"].isin(PAPER_METHODS)
            ]
            best, cls = _best(g), classes.get((p, e))
            want = CLASS_TO_METHOD.get(cls) if cls else None
            flags.append(None if best is None or want is None else best == want)
            rows.append(
                {
                    "plant": p,
                    "excitation": e,
                    "our class": cls or "—",
                    "map says": R.METHOD_LABELS.get(want, "—"),
                    "our best": R.METHOD_LABELS.get(best, "—"),
                    **_rmse_cols(g),
                }
            )
        verdict, why = _all_or_none(flags)
        return verdict, why, pd.DataFrame(rows)

    v.verdicts, v.why, v.evidence = _per_protocol(inp, judge)
    return v


def claim_n3arx_trails(inp: Inputs) -> Verdict:
    rule = "In every plant × excitation cell N3ARX's mean test RMSE exceeds both kSINDYc's and NL2SQ's."
    v = Verdict("N3ARX trails kSINDYc and NL2SQ in RMSE", "§4.2", rule)

    def judge(ct: pd.DataFrame, pr: str) -> tuple[str, str, pd.DataFrame]:
        rows, flags = [], []
        for p, e in _plants_excs(ct):
            g = ct[
                (ct["plant"] == p)
                & (ct["excitation"] == e)
                & ct["method"].isin(PAPER_METHODS)
            ]
            r = {m: g[g["method"] == m]["rmse"] for m in PAPER_METHODS}
            if any(x.empty for x in r.values()):
                flags.append(None)
            else:
                n, k, s = (float(r[m].iloc[0]) for m in ("n3arx", "ksindyc", "nl2sq"))
                flags.append(bool(n > k and n > s))
            rows.append(
                {
                    "plant": p,
                    "excitation": e,
                    **_rmse_cols(g),
                    "holds": _yes_no(flags[-1]),
                }
            )
        verdict, why = _all_or_none(flags)
        return verdict, why, pd.DataFrame(rows)

    v.verdicts, v.why, v.evidence = _per_protocol(inp, judge)
    return v


# ----------------------------------------------------------- data-size claims (ablation)


def data_needs(runs: pd.DataFrame) -> pd.DataFrame:
    """Per protocol, plant, excitation, method of the data-size ablation: the smallest
    training fraction from which on the mean test fit % stays ≥ :data:`FIT_OK` (inf if
    never), and the fit at the smallest fraction."""
    sub = R.ablation_runs(runs, "train_fraction") if len(runs) else runs
    if sub is None or sub.empty:
        return pd.DataFrame()
    rows = []
    for (pr, p, e, m), g in sub.groupby(
        ["protocol", "plant", "excitation", "method"], sort=False
    ):
        fr = sorted(g["train_fraction"].unique())
        fits = {f: _fit_mean(g[g["train_fraction"] == f]) for f in fr}
        need = math.inf
        for f in reversed(fr):  # walk down while it stays accurate
            if fits[f] >= FIT_OK:
                need = f
            else:
                break
        rows.append(
            {
                "protocol": pr,
                "plant": p,
                "excitation": e,
                "method": m,
                "need": need,
                "smallest": fr[0],
                "fit_smallest": fits[fr[0]],
                "n_seeds": g["seed"].nunique(),
                "fits": "; ".join(f"{f:g}: {fits[f]:.3g}" for f in fr),
            }
        )
    return pd.DataFrame(rows)


def _need_claim(
    inp: Inputs,
    name: str,
    source: str,
    rule: str,
    test: Callable[[dict[str, pd.Series]], bool | None],
) -> Verdict:
    v = Verdict(name, source, rule)
    needs = data_needs(inp.runs)
    for pr in PROTOCOLS:
        d = needs[needs["protocol"] == pr] if len(needs) else needs
        if d.empty:
            v.verdicts[pr], v.why[pr] = (
                "not testable",
                f"no data-size ablation runs under the {pr} protocol",
            )
            continue
        flags, rows = [], []
        for (p, e), g in d.groupby(["plant", "excitation"], sort=False):
            by_m = {r["method"]: r for _, r in g.iterrows()}
            flags.append(test(by_m))
            rows.append(
                {
                    "protocol": pr,
                    "plant": p,
                    "excitation": e,
                    **{
                        f"{R.METHOD_LABELS.get(m, m)} needs (fit % by fraction)": f"{r['need']:g} ({r['fits']})"
                        for m, r in by_m.items()
                        if m in PAPER_METHODS
                    },
                    "holds": _yes_no(flags[-1]),
                }
            )
        known = [f for f in flags if f is not None]
        verdict, why = _all_or_none(
            flags, n_needed=len(known) // 2 + 1 if known else None
        )
        v.verdicts[pr], v.why[pr] = (
            verdict,
            why + f" (seeds: {int(d['n_seeds'].max())})",
        )
        v.evidence = (
            pd.concat([v.evidence, pd.DataFrame(rows)], ignore_index=True)
            if v.evidence is not None
            else pd.DataFrame(rows)
        )
    return v


def _needs(by_m: dict[str, pd.Series], *methods: str) -> list[float] | None:
    if any(m not in by_m for m in methods):
        return None
    return [float(by_m[m]["need"]) for m in methods]


def claim_remark1_data(inp: Inputs) -> Verdict:
    def test(by_m: dict[str, pd.Series]) -> bool | None:
        n = _needs(by_m, "n3arx", "ksindyc", "nl2sq")
        return None if n is None else bool(n[0] > n[1] and n[0] > n[2])

    return _need_claim(
        inp,
        "Remark 1: N3ARX requires a large training set",
        "Remark 1",
        f"Data need = the smallest training fraction from which on the mean test fit % stays ≥ {FIT_OK:g} (inf if never). On a majority of ablated plants N3ARX's data need is strictly larger than both kSINDYc's and NL2SQ's.",
        test,
    )


def claim_remark2_data(inp: Inputs) -> Verdict:
    v = Verdict(
        "Remark 2: NL2SQ crashes with less measured I-O data",
        "Remark 2",
        f"At the smallest training fraction of the data-size ablation NL2SQ fails, diverges or has a mean test fit % below {FIT_OK:g}, on a majority of ablated plants.",
    )
    needs = data_needs(inp.runs)
    for pr in PROTOCOLS:
        d = (
            needs[(needs["protocol"] == pr) & (needs["method"] == "nl2sq")]
            if len(needs)
            else needs
        )
        if d.empty:
            v.verdicts[pr], v.why[pr] = (
                "not testable",
                f"no NL2SQ data-size runs under the {pr} protocol",
            )
            continue
        flags = [bool(not (f >= FIT_OK)) for f in d["fit_smallest"]]
        verdict, why = _all_or_none(flags, n_needed=len(flags) // 2 + 1)
        v.verdicts[pr], v.why[pr] = verdict, why
        ev = d[["plant", "excitation", "smallest", "fit_smallest", "fits"]].assign(
            protocol=pr
        )
        v.evidence = (
            ev if v.evidence is None else pd.concat([v.evidence, ev], ignore_index=True)
        )
    return v


def claim_remark3_data(inp: Inputs) -> Verdict:
    def test(by_m: dict[str, pd.Series]) -> bool | None:
        n = _needs(by_m, "ksindyc", "nl2sq", "n3arx")
        return (
            None if n is None else bool(n[0] <= min(n[1], n[2]) and math.isfinite(n[0]))
        )

    return _need_claim(
        inp,
        "Remark 3: kSINDYc requires less data",
        "Remark 3, Table 2",
        "Data need as for Remark 1. On a majority of ablated plants kSINDYc's data need is finite and not larger than NL2SQ's and N3ARX's.",
        test,
    )


def claim_remark2_knowledge(inp: Inputs) -> Verdict:
    v = Verdict(
        "Remark 2: NL2SQ requires knowledge of the process parameters and operating region",
        "Remark 2",
        "A statement about the method's inputs, not about results.",
    )
    v.verdicts = dict.fromkeys(PROTOCOLS, "not testable")
    v.why = dict.fromkeys(
        PROTOCOLS,
        "true by construction here: NL2SQ is given the plant's equations and starts from perturbed true parameters; no experiment can refute it",
    )
    return v


CLAIMS: tuple[Callable[[Inputs], Verdict], ...] = (
    claim_class_invariance,
    claim_ksindyc_high,
    claim_n3arx_cstr_he,
    claim_fewer_terms,
    claim_class_map,
    claim_n3arx_trails,
    claim_remark1_step,
    claim_remark1_prbs,
    claim_remark1_data,
    claim_remark1_time,
    claim_remark2_nl2sq,
    claim_remark2_knowledge,
    claim_remark2_data,
    claim_remark3_time,
    claim_remark3_data,
)


# ---------------------------------------------------------------------------- Tables 5-6


CELL_NAMES = (
    ("op_agree", "operating point"),
    ("delta0_agree", "Δ0"),
    ("level_agree", "class of NL"),
    ("best_agree", "best method"),
)


def _v(flag: Any) -> str:
    if flag is None or (isinstance(flag, float) and math.isnan(flag)):
        return "not testable"
    if isinstance(flag, str):
        flag = flag.strip().lower() == "true"
    return "replicated" if bool(flag) else "not replicated"


def table56_verdicts(inp: Inputs) -> pd.DataFrame:
    """One row per cell of Tables 5-6: ours under both protocols, the paper's, verdicts."""
    rows = []
    for exc, t in inp.table56.items():
        tname = "Table 5" if exc == "step" else "Table 6"
        for _, r in t.iterrows():
            pl = R.PLANT_LABELS.get(r["plant"], r["plant"])
            op_o = ", ".join(f"{v:.4g}" for v in json.loads(r["op_ours"]))
            op_p = ", ".join(f"{v:g}" for v in json.loads(r["op_paper"]))
            d0 = f"{r['delta0']:.4g} ± {r['delta0_std']:.2g} (n={int(r['n_seeds'])})"
            wins_p = _wins(r.get("wins_paper_protocol"))
            wins_h = _wins(r.get("wins_holdout"))
            same = "same (independent of the protocol)"
            cells = [
                (
                    "operating point",
                    f"({op_o})",
                    same,
                    f"({op_p})",
                    _v(r["op_agree"]),
                    _v(r["op_agree"]),
                    f"every coordinate within {R.OP_RTOL:.0%}",
                ),
                (
                    "Δ0",
                    d0,
                    same,
                    f"{r['delta0_paper']:g}",
                    _v(r["delta0_agree"]),
                    _v(r["delta0_agree"]),
                    "within 10 % of the printed value",
                ),
                (
                    "class of NL",
                    f"{r['level']} (seeds: {r['levels']})",
                    same,
                    str(r["level_paper"]),
                    _v(r["level_agree"]),
                    _v(r["level_agree"]),
                    "same Eq. 8 class",
                ),
                (
                    "best method",
                    f"{R._mlabel(r['best_paper_protocol'])} ({wins_p})",
                    f"{R._mlabel(r['best_holdout'])} ({wins_h})",
                    R._mlabel(r["best_paper"]),
                    _v(r["best_agree"]),
                    _v(r["best_agree_holdout"]),
                    "lowest mean test RMSE of kSINDYc, N3ARX, NL2SQ",
                ),
            ]
            for name, ours_p, ours_h, pap, vp, vh, rule in cells:
                rows.append(
                    {
                        "table": tname,
                        "process": pl,
                        "cell": name,
                        "ours (paper protocol)": ours_p,
                        "ours (holdout)": ours_h,
                        "paper": pap,
                        "verdict (paper protocol)": vp,
                        "verdict (holdout)": vh,
                        "rule": rule,
                    }
                )
    return pd.DataFrame(rows)


def _wins(s: Any) -> str:
    if not isinstance(s, str) or not s:
        return "no runs"
    w = json.loads(s)
    if not w:
        return "no runs"
    return (
        "best on "
        + ", ".join(f"{R.METHOD_LABELS.get(m, m)} {k}" for m, k in w.items())
        + " seeds"
    )


def table56_rows(inp: Inputs) -> pd.DataFrame:
    """A verdict per row of Tables 5-6: replicated when its class and its best method
    both agree (the row's two claims); Δ0 and the operating point are reported."""
    rows = []
    for exc, t in inp.table56.items():
        for _, r in t.iterrows():
            row = {
                "table": "Table 5" if exc == "step" else "Table 6",
                "process": R.PLANT_LABELS.get(r["plant"], r["plant"]),
            }
            for pr, col in (("paper", "best_agree"), ("holdout", "best_agree_holdout")):
                cls, best = _v(r["level_agree"]), _v(r[col])
                if "not testable" in (cls, best):
                    row[f"row verdict ({pr})"] = "not testable"
                else:
                    row[f"row verdict ({pr})"] = (
                        "replicated"
                        if cls == best == "replicated"
                        else "not replicated"
                    )
            rows.append(row)
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------- rendering


def _md(frame: pd.DataFrame | None) -> str:
    if frame is None or frame.empty:
        return "_no data_\n"
    return R.formatted(frame).to_markdown(index=False) + "\n"


def deviations(path: Path) -> pd.DataFrame:
    """``replication/deviations.yaml`` as a frame (id, topic, paper, ours, why)."""
    if not path.is_file():
        return pd.DataFrame()
    items = yaml.safe_load(path.read_text()) or []
    return pd.DataFrame(items, columns=["id", "topic", "paper", "ours", "why"])


def study_section(folder: Path, missing: str) -> str:
    """A study's committed results (``replication/<folder>``): its Markdown tables
    (headings demoted), else its JSON files rendered as tables; its figures; links to
    its JSON. ``missing`` is said when the study has written nothing."""
    files = sorted(folder.glob("*.json")) if folder.is_dir() else []
    tables = sorted(folder.glob("*.md")) if folder.is_dir() else []
    if not files and not tables:
        return f"_{missing} (replication/{folder.name}/)._\n"
    parts = []
    for table in tables:
        parts.append(
            re.sub(
                r"^(#+) ",
                lambda m: "#" * (len(m.group(1)) + 2) + " ",
                table.read_text(),
                flags=re.M,
            )
        )
    if not tables:
        for f in files:
            try:
                data = json.loads(f.read_text())
            except json.JSONDecodeError as err:
                parts.append(f"`{f.name}`: unreadable ({err})\n")
                continue
            parts.append(f"From `{folder.name}/{f.name}`:\n")
            parts.append(_json_tables(data))
    for png in sorted(folder.glob("*.png")):
        parts.append(f"![{png.stem}]({folder.name}/{png.name})\n")
    if files:
        parts.append(
            "Numbers: "
            + ", ".join(f"[`{f.name}`]({folder.name}/{f.name})" for f in files)
            + "\n"
        )
    return "\n".join(parts)


def cascaded_tanks_section(folder: Path) -> str:
    """The Cascaded Tanks study (measured data), when it has written its results."""
    return study_section(folder, "The Cascaded Tanks study has not written its results")


def crosscheck_section(folder: Path) -> str:
    """The simulator cross-check against DaISy 98-002 (``nlsysid-crosscheck``)."""
    return study_section(
        folder, "The simulator cross-check (`nlsysid-crosscheck`) has not run"
    )


def _json_tables(data: Any) -> str:
    if isinstance(data, list) and data and all(isinstance(x, dict) for x in data):
        return _md(pd.json_normalize(data))
    if isinstance(data, dict):
        scalars = {k: v for k, v in data.items() if not isinstance(v, dict | list)}
        out = (
            [_md(pd.DataFrame([{"key": k, "value": v} for k, v in scalars.items()]))]
            if scalars
            else []
        )
        for k, v in data.items():
            if isinstance(v, dict | list):
                out.append(f"*{k}*\n\n" + _json_tables(v))
        return "\n".join(out)
    if isinstance(data, list):
        return "```\n" + json.dumps(data, indent=1)[:4000] + "\n```\n"
    return f"`{data}`\n"


def headline(
    inp: Inputs,
    verdicts: Sequence[Verdict],
    cells: pd.DataFrame,
    rows: pd.DataFrame,
    quick: bool,
) -> dict[str, Any]:
    """The numbers ``dvc metrics show`` prints."""
    runs = inp.runs
    out: dict[str, Any] = {
        "quick": bool(quick),
        "runs": len(runs),
        "runs_diverged": int((runs["status"] == "diverged").sum()) if len(runs) else 0,
        "runs_failed": int((runs["status"] == "failed").sum()) if len(runs) else 0,
    }
    for pr, col in (
        ("paper", "verdict (paper protocol)"),
        ("holdout", "verdict (holdout)"),
    ):
        d: dict[str, Any] = {}
        for key, name in CELL_NAMES:
            sub = cells[cells["cell"] == name] if len(cells) else cells
            d[key] = int((sub[col] == "replicated").sum()) if len(sub) else 0
        d["cells"] = int(len(cells) // max(1, len(CELL_NAMES))) if len(cells) else 0
        d["rows_replicated"] = (
            int((rows[f"row verdict ({pr})"] == "replicated").sum()) if len(rows) else 0
        )
        for name in VERDICTS:
            d[f"claims_{name.replace(' ', '_')}"] = sum(
                v.verdicts.get(pr) == name for v in verdicts
            )
        t4 = inp.table4.get(pr, pd.DataFrame())
        if len(t4):
            r = t4["ratio"].to_numpy(dtype=float)
            r = r[np.isfinite(r) & (r > 0)]
            d["table4_median_abs_log10_ratio"] = (
                float(np.median(np.abs(np.log10(r)))) if r.size else None
            )
        out[pr] = d
    return out


def render(
    inp: Inputs, *, store: str, quick: bool, repo: Path, out: Path
) -> tuple[str, dict[str, Any]]:
    """REPORT.md's text and the headline metrics."""
    verdicts = [c(inp) for c in CLAIMS]
    cells = table56_verdicts(inp)
    rows = table56_rows(inp)
    runs = inp.runs
    L: list[str] = []
    add = L.append
    add(
        "# Replication report: System identification in coherence with nonlinearity measure\n"
    )
    add("_Generated by `nlsysid-replicate` from tracked runs; do not edit by hand._\n")
    if quick:
        add(
            "> **QUICK MODE**: short horizons and one seed. These numbers check that the pipeline runs; they are not the replication.\n"
        )
    add("## Provenance\n")
    add(f"* Store: `{store}`; {len(runs)} runs " + _run_counts(runs))
    if len(runs):
        cv = sorted(set(runs["code_version"].dropna().astype(str)))
        add(
            f"* Code version(s) of the runs: {', '.join(f'`{c}`' for c in cv) or 'unknown'}"
        )
        add(
            f"* Seeds: paper protocol {_seeds(runs, 'paper')}; holdout {_seeds(runs, 'holdout')}"
        )
    add(
        "* Regenerate: `dvc repro` (whole pipeline) or `nlsysid-replicate --tracking-uri <store>` (tables, figures, report from whatever runs are tracked).\n"
    )
    add("## Verdicts at a glance\n")
    glance = pd.DataFrame(
        [
            {
                "claim": v.claim,
                "source": v.source,
                "paper protocol": v.verdicts.get("paper", "—"),
                "holdout": v.verdicts.get("holdout", "—"),
            }
            for v in verdicts
        ]
    )
    add(_md(glance))
    add(
        "Tables 5-6, one verdict per row (a row is replicated when its class of nonlinearity and its best method both agree):\n"
    )
    add(_md(rows))
    add("## How verdicts are decided\n")
    add(
        "* **Seeds.** Every number of ours pools the seeds of its cell: mean ± sample standard deviation over the seeds whose run finished with a finite test RMSE; seeds that diverged (free run blew up, RMSE = inf) or failed are counted beside it.\n"
        "* **Best method.** The one of kSINDYc, N3ARX and NL2SQ with the lowest mean test RMSE, a diverged or failed seed counting as +inf (so a method that ever diverges ranks behind one that never does); the seeds each method won are listed.\n"
        f"* **Accurate.** A model mimics the plant (is acceptable, satisfactory, accurate) when its mean test fit % = 100 (1 - NRMSE) is at least {FIT_OK:g}; a diverged seed counts as -inf.\n"
        f"* **Agreement with the printed tables.** Δ0 agrees within 10 % of the printed value (the CANM module's `VALUE_RTOL`); an operating point when every printed coordinate is within {R.OP_RTOL:.0%}; a class or a best method when identical.\n"
        "* **Protocols.** _paper_: a random 70 % of the samples of one record train, the free run is scored on the other 30 % (paper Eqs. 29-31). _holdout_: train on one record, score the free run on a fresh excitation (another PRBS draw; another step size). Every verdict is given under both.\n"
        + _excitation_note(runs)
        + "* **Verdict words.** _replicated_: the rule holds; _not replicated_: it fails (the counts say where); _not testable_: no runs can decide it, or the statement is not about results.\n"
        "* Nothing is rounded or tuned toward the paper: thresholds are fixed in `nlsysid/report.py` before any run; numbers are shown with 4 significant figures, the CSV files hold full precision.\n"
    )
    add("## Tables 5 and 6, cell by cell\n")
    for exc, n in (("step", 5), ("prbs", 6)):
        add(
            f"### Table {n} (u_{'nom' if exc == 'step' else 'prbs'}): ours beside the paper's\n"
        )
        add(
            _md(R.table56_wide(inp.table56[exc]))
            if len(inp.table56[exc])
            else "_no data_\n"
        )
    add("### Every cell's verdict\n")
    add(_md(cells))
    add("## The paper's claims\n")
    for i, v in enumerate(verdicts, 1):
        add(f"### {i}. {v.claim} ({v.source})\n")
        add(f"*Rule:* {v.rule}\n")
        for pr in PROTOCOLS:
            add(f"* **{pr} protocol: {v.verdicts.get(pr, '—')}** — {v.why.get(pr, '')}")
        add("")
        if v.evidence is not None and len(v.evidence):
            add(_md(v.evidence))
    add("## Table 4: test RMSE, ours (mean ± std over seeds) beside the paper's\n")
    for pr in PROTOCOLS:
        t = inp.table4[pr]
        add(f"### {pr} protocol\n")
        add(_md(R.table4_wide(t)) if len(t) else "_no data_\n")
    add("## Figures\n")
    add(_figures_md(inp.figures, out))
    add("## Beyond the paper\n")
    add(
        "### CANM interpretation search (Δ0 under every reading the paper leaves open)\n"
    )
    add(
        "Every combination of the readings CANM leaves open (linearisation point, initial "
        "state of the linear model, normalisation, settling band, window) for each cell, "
        "beside the printed Δ0; a reading reproduces a value within 10 %. The search draws "
        "its PRBS with `default_rng(0)`, not with the runs' seed streams, so under PRBS its "
        "default-reading Δ0 differs from Tables 5-6 by the realisation (full list: "
        "`tables/canm_search_full.csv`; figure `canm_search`).\n"
    )
    add(_md(_search_view(inp.extras["canm_search"])))
    add("### kSINDYc against plain SINDYc\n")
    add(_md(_kvs_view(inp.extras["ksindyc_vs_sindyc"])))
    add("### Data-size ablation (test RMSE by training fraction)\n")
    add(
        _md(
            R.ablation_wide(
                inp.extras["data_size"], "train_fraction", lambda f: f"{f:g}"
            )
        )
    )
    add("### Noise ablation (test RMSE by SNR, dB; inf = noise-free)\n")
    add(
        _md(
            R.ablation_wide(
                inp.extras["noise"],
                "noise_snr",
                lambda f: "noise-free" if math.isinf(f) else f"{f:g} dB",
            )
        )
    )
    add("### Job times per method (all tracked runs)\n")
    add(_md(inp.extras["timing"]))
    add("## Cascaded Tanks (measured data)\n")
    add(cascaded_tanks_section(repo / "replication" / "cascaded_tanks"))
    add("## The CSTR simulator against an independent simulation (DaISy 98-002)\n")
    add(
        "`nlsysid-crosscheck` integrates our CSTR under the coolant flow of J. Espinosa's "
        "simulation of the same plant from its first state; the record reproduces to "
        "about 98 % with a faithful simulator (its notes), not exactly. It was made with "
        "the classic E/R = 1.0e4 K; ours is 9980 K (deviation `cstr_E_over_R`).\n"
    )
    add(crosscheck_section(repo / "replication" / "crosscheck"))
    add("## Deviations from the paper\n")
    add(_md(deviations(repo / "replication" / "deviations.yaml")))
    return "\n".join(L) + "\n", headline(inp, verdicts, cells, rows, quick)


def _run_counts(runs: pd.DataFrame) -> str:
    if runs.empty:
        return ""
    c = runs.groupby(["experiment", "status"]).size().unstack(fill_value=0)
    return (
        "("
        + "; ".join(
            f"{e}: " + ", ".join(f"{k} {s}" for s, k in r.items() if k)
            for e, r in c.iterrows()
        )
        + ")."
    )


def _excitation_note(runs: pd.DataFrame) -> str:
    """Which training records have a constant input (excitation order 0), from the runs."""
    col = "data_excitation_order"
    if runs.empty or col not in runs or runs[col].isna().all():
        return ""
    known = runs.dropna(subset=[col])
    flat = known[known[col] == 0]
    if flat.empty:
        return (
            f"* **Excitation.** The training input of every run with a recorded order "
            f"({len(known)}) is persistently exciting (order >= "
            f"{int(known[col].min())}, `data/excitation_order`).\n"
        )
    kinds = sorted(set(flat["excitation"].astype(str)))
    why = (
        " The paper's step starts at the first sample, so its records never change "
        "the input."
        if "step" in kinds
        else ""
    )
    return (
        f"* **Excitation.** In {len(flat)} of {len(known)} runs the training input is "
        f"constant (excitation order 0, `data/excitation_order`; excitation: "
        f"{', '.join(kinds)}).{why} A black-box model (kSINDYc, SINDYc, "
        "N3ARX, ARX) cannot learn from such a record how the output depends on the "
        "input, so under the holdout protocol, whose test step goes to another level, "
        "its prediction is an extrapolation the data do not support; NL2SQ carries "
        "that dependence in the plant's balances. Under the paper protocol the test "
        "samples share the training input.\n"
    )


def _seeds(runs: pd.DataFrame, pr: str) -> str:
    s = (
        sorted({int(v) for v in R.main_runs(runs, pr)["seed"].dropna()})
        if len(runs)
        else []
    )
    return ", ".join(map(str, s)) or "none"


def _figures_md(figs: list[Path], out: Path) -> str:
    """The paper's figures first (Figs. 2-13, by number), then the extra ones."""
    if not figs:
        return "_no figures_\n"

    def key(f: Path) -> tuple[int, str]:
        m = re.match(r"fig(\d+)_", f.name)
        return (int(m.group(1)) if m else 99, f.name)

    lines = []
    for f in sorted(figs, key=key):
        m = re.match(r"fig(\d+)_", f.name)
        cap = f"Paper Fig. {int(m.group(1))}" if m else "Beyond the paper"
        cap += " (holdout protocol)" if f.stem.endswith("_holdout") else ""
        lines.append(
            f"**{cap}: `{f.stem}`** ([PDF](figures/{f.stem}.pdf))\n\n![{f.stem}](figures/{f.name})\n"
        )
    return "\n".join(lines)


def _search_view(s: pd.DataFrame) -> pd.DataFrame:
    if s.empty:
        return s
    cols = [
        "plant",
        "excitation",
        "paper_delta0",
        "paper_level",
        "default_delta0",
        "default_level",
        "n_readings",
        "n_value_match",
        "n_class_match",
        "closest_reading",
        "closest_delta0",
    ]
    return s[[c for c in cols if c in s.columns]]


def _kvs_view(k: pd.DataFrame) -> pd.DataFrame:
    if k.empty:
        return k
    rows = []
    for _, r in k.iterrows():
        rows.append(
            {
                "protocol": r["protocol"],
                "plant": r["plant"],
                "excitation": r["excitation"],
                "kSINDYc terms": f"{r['ksindyc_terms']:.3g}",
                "SINDYc terms": f"{r['sindyc_terms']:.3g}",
                "kSINDYc RMSE": R.fmt_stat(
                    {
                        "n": r["ksindyc_n"],
                        "n_ok": r["ksindyc_n"] - r["ksindyc_n_bad"],
                        "n_diverged": r["ksindyc_n_bad"],
                        "mean": r["ksindyc_rmse"],
                        "std": r["ksindyc_rmse_std"],
                    }
                ),
                "SINDYc RMSE": R.fmt_stat(
                    {
                        "n": r["sindyc_n"],
                        "n_ok": r["sindyc_n"] - r["sindyc_n_bad"],
                        "n_diverged": r["sindyc_n_bad"],
                        "mean": r["sindyc_rmse"],
                        "std": r["sindyc_rmse_std"],
                    }
                ),
                "kSINDYc fit s": f"{r['ksindyc_fit_s']:.3g}",
                "SINDYc fit s": f"{r['sindyc_fit_s']:.3g}",
            }
        )
    return pd.DataFrame(rows)
