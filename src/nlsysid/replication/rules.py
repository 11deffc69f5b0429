"""How a claim of the paper is judged: the verdict words, the thresholds, the cell numbers.

A claim is judged over the tidy runs frame, twice: under the paper protocol (random
70/30 of one record, paper Eqs. 29-31) and under the holdout protocol (a fresh
excitation), each by the explicit rule printed beside it. Every verdict is one of
:data:`VERDICTS`. The thresholds are fixed here, before any run, and never adjusted
toward the paper:

* :data:`FIT_OK` - a model "mimics" / is "acceptable" / "satisfactory" / "accurate" when
  its mean test fit % over the seeds is at least 90 (NRMSE ≤ 0.1); a diverged or failed
  seed counts as fit = -inf, so the mean is then -inf.
* "Every" claims must hold in every cell; "more/less data" claims (comparisons of data
  needs) in a majority of plants (:func:`judge_cells`).
* :data:`TIME_FACTOR` - a timing claim's cell is decided only when the CPU times differ
  by more than this factor *and* by more than the sum of their seed spreads
  (:func:`time_order`); otherwise it is a *tie* and does not count
  (:func:`judge_decided`). Several methods' CPU times lie close together, and CPU time
  too grows a little under contention, so a strict ``<`` would flip cells between reruns.

The agreement of Tables 5-6 with the printed values is :mod:`~nlsysid.replication.agreement`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cache
from importlib.resources import files
from typing import Any

import numpy as np
import pandas as pd
import yaml

from nlsysid.plants import PAPER_PLANTS
from nlsysid.replication.inputs import Inputs
from nlsysid.replication.labels import PROTOCOLS, plant_order
from nlsysid.replication.stats import fmt_stat, main_runs, seed_stats

VERDICTS = ("replicated", "not replicated", "not testable")
#: fit % at or above which a model is "accurate" (mimics the plant)
FIT_OK = 90.0
#: CPU times of two methods closer than this factor (or than their seed spreads) tie
TIME_FACTOR = 1.5
#: a timing cell within the margin: neither holds nor fails
TIE = "tie"
#: the wording of every claim (package data beside this module)
CLAIM_TEXTS = "claims.yaml"
#: one cell of a claim: ``(cell table, plant, excitation) -> (holds, evidence row)``
CellJudge = Callable[[pd.DataFrame, str, str], tuple[bool | None, dict[str, Any]]]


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


def yes_no(flag: bool | None) -> str:
    """A claim's per-cell evidence: "yes", "no", or "—" where nothing decides it."""
    return "—" if flag is None else ("yes" if flag else "no")


def fit_mean(g: pd.DataFrame) -> float:
    """Mean test fit % over seeds; a diverged or failed seed counts as -inf."""
    if g.empty:
        return math.nan
    v = g["test_fit_percent"].to_numpy(dtype=float)
    bad = (g["status"] != "ok").to_numpy() | ~np.isfinite(v)
    return -math.inf if bad.any() else float(v.mean())


def cell_table(runs: pd.DataFrame, protocol: str) -> pd.DataFrame:
    """Per plant × excitation × method of ``protocol``'s main runs: RMSE stats, mean fit
    %, fit time, active terms, over seeds."""
    sub = main_runs(runs, protocol) if len(runs) else runs
    rows = []
    if sub is None or sub.empty:
        return pd.DataFrame(
            columns=["plant", "excitation", "method", "fit", "fit_s", "terms", "rmse"]
        )
    for (p, e, m), g in sub.groupby(["plant", "excitation", "method"], sort=False):
        s = seed_stats(g["test_rmse"], g["status"])
        fits = g["test_fit_percent"].to_numpy(dtype=float)
        rows.append(
            {
                "plant": p,
                "excitation": e,
                "method": m,
                "n": s["n"],
                "rmse": s["rank_value"],
                "rmse_text": fmt_stat(s),
                "fit": fit_mean(g),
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


def judge_cells(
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


def time_order(a: float, a_std: float, b: float, b_std: float) -> int:
    """+1 when time ``a`` is clearly longer than ``b``, -1 when clearly shorter, 0 a tie:
    clearly means by more than :data:`TIME_FACTOR` and by more than ``a_std + b_std``."""
    if abs(a - b) <= a_std + b_std:
        return 0
    if a > TIME_FACTOR * b:
        return 1
    if b > TIME_FACTOR * a:
        return -1
    return 0


def judge_decided(flags: Sequence[bool | str | None]) -> tuple[str, str]:
    """A universal claim over the cells that decide it: :data:`TIE` cells (within the
    margin) are set aside, ``None`` cells have no runs. *Not replicated* as soon as one
    decided cell fails; *replicated* when every decided cell holds and every cell has
    runs; *not testable* when no cell decides (or some lack runs and none fails)."""
    n_tie = sum(f == TIE for f in flags)
    decided = [f for f in flags if f is not None and f != TIE]
    missing = sum(f is None for f in flags)
    k = sum(bool(f) for f in decided)
    text = (
        f"holds in {k} of {len(decided)} decided cells; {n_tie} of {len(flags)} tie "
        f"(CPU times within a factor {TIME_FACTOR:g} or within their seed spread)"
    )
    if missing:
        text += f"; {missing} cell(s) without runs"
    if k < len(decided):
        return "not replicated", text
    if not decided or missing:
        return "not testable", text
    return "replicated", text


def claim_cells(ct: pd.DataFrame) -> list[tuple[str, str]]:
    """The cells a claim ranges over: the paper's five plants (whether or not they have
    runs) and any other tracked plant, under both excitations."""
    plants = plant_order({*PAPER_PLANTS, *ct["plant"]})
    return [(p, e) for p in plants for e in ("step", "prbs")]


def cell_classes(inp: Inputs) -> dict[tuple[str, str], str]:
    """Our Eq. 8 class per (plant, excitation), from the Δ0 cells."""
    c = inp.canm_cells
    return {} if c.empty else {(r.plant, r.excitation): r.level for r in c.itertuples()}


def per_protocol(
    inp: Inputs, judge: Callable[[pd.DataFrame, str], tuple[str, str, pd.DataFrame]]
) -> tuple[dict[str, str], dict[str, str], pd.DataFrame | None]:
    """``judge`` applied to each protocol's :func:`cell_table`: the verdicts, their
    reasons and the evidence of both protocols in one frame (column ``protocol``)."""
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


@cache
def claim_texts() -> dict[str, dict[str, str]]:
    """Every claim's wording (``claims.yaml``): ``claim``, ``source`` and ``rule``."""
    text = files("nlsysid.replication").joinpath(CLAIM_TEXTS).read_text("utf-8")
    return yaml.safe_load(text)


def new_verdict(key: str) -> Verdict:
    """The not yet judged :class:`Verdict` of claim ``key`` of ``claims.yaml``."""
    t = claim_texts()[key]
    return Verdict(t["claim"], t["source"], t["rule"].format(fit_ok=f"{FIT_OK:g}"))


def judge_per_cell(
    inp: Inputs,
    key: str,
    cells: Callable[[pd.DataFrame], list[tuple[str, str]]],
    cell: CellJudge,
    note: str = "",
) -> Verdict:
    """Claim ``key`` judged under each protocol over ``cells(cell table)``, one
    ``cell(...)`` per cell, by :func:`judge_cells` (``note`` is added to the reason)."""
    v = new_verdict(key)

    def judge(ct: pd.DataFrame, pr: str) -> tuple[str, str, pd.DataFrame]:
        flags, rows = [], []
        for p, e in cells(ct):
            flag, row = cell(ct, p, e)
            flags.append(flag)
            rows.append(row)
        verdict, why = judge_cells(flags)
        return verdict, why + note, pd.DataFrame(rows)

    v.verdicts, v.why, v.evidence = per_protocol(inp, judge)
    return v
