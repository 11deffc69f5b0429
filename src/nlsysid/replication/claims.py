"""The paper's claims, each a rule over the tidy runs frame (and our Δ0 classes).

Every ``claim_*`` function takes the report's :class:`~nlsysid.replication.inputs.Inputs`
(of them it reads only ``runs`` and ``canm_cells``) and returns a
:class:`~nlsysid.replication.rules.Verdict`: the verdict under each protocol, the counts
behind it (``why``) and the per-cell evidence. :data:`CLAIMS` lists them in the order
of the report. How a rule is judged, and its thresholds: :mod:`~nlsysid.replication.rules`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd

from nlsysid.methods import PAPER_METHODS
from nlsysid.replication import mismatch, paper
from nlsysid.replication.data_claims import (
    claim_remark1_data,
    claim_remark2_data,
    claim_remark3_data,
)
from nlsysid.replication.inputs import Inputs
from nlsysid.replication.labels import METHOD_LABELS, PROTOCOLS, plant_order
from nlsysid.replication.rules import (
    FIT_OK,
    TIE,
    TIME_FACTOR,
    Verdict,
    cell_classes,
    claim_cells,
    judge_cells,
    judge_decided,
    judge_per_cell,
    new_verdict,
    per_protocol,
    time_order,
    yes_no,
)
from nlsysid.replication.stats import main_runs

#: the paper's map from the class of nonlinearity to the method (§4.2, Tables 5-6)
CLASS_TO_METHOD = {"mild": "n3arx", "medium": "nl2sq", "high": "ksindyc"}


def _get(ct: pd.DataFrame, p: str, e: str, m: str) -> pd.Series | None:
    g = ct[(ct["plant"] == p) & (ct["excitation"] == e) & (ct["method"] == m)]
    return None if g.empty else g.iloc[0]


def _fmt_fit(r: pd.Series | None) -> str:
    if r is None:
        return "—"
    if not math.isfinite(r["fit"]):
        return "diverged/failed seed"
    return f"{r['fit']:.4g} ± {r['fit_std']:.2g}" if r["n"] > 1 else f"{r['fit']:.4g}"


def _fmt_spread(r: pd.Series | None, col: str, unit: str = "") -> str:
    """Mean ± std of ``col`` over seeds (3 significant figures)."""
    if r is None:
        return "—"
    if r["n"] > 1:
        return f"{r[col]:.3g} ± {r[col + '_std']:.2g}{unit}"
    return f"{r[col]:.3g}{unit}"


def claim_class_invariance(inp: Inputs) -> Verdict:
    c = inp.canm_cells
    v = new_verdict("class_invariance")
    if c.empty:
        v.verdicts = dict.fromkeys(PROTOCOLS, "not testable")
        v.why = dict.fromkeys(PROTOCOLS, "no Δ0 table")
        return v
    rows, flags = [], []
    for p in plant_order(c["plant"]):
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
    verdict, why = judge_cells(flags)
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
    classes = cell_classes(inp)
    paper_high = {
        p for p, r in paper.tables()["table5"].items() if r["level"] == "high"
    }

    def cells(ct: pd.DataFrame) -> list[tuple[str, str]]:
        return [
            (p, e)
            for p, e in claim_cells(ct)
            if p in paper_high or classes.get((p, e)) == "high"
        ]

    def cell(ct: pd.DataFrame, p: str, e: str) -> tuple[bool | None, dict[str, Any]]:
        g = _paper_methods(ct, p, e)
        best = _best(g)
        row = {
            "plant": p,
            "excitation": e,
            "our class": classes.get((p, e), "—"),
            **_rmse_cols(g),
            "best": METHOD_LABELS.get(best, best),
        }
        return (None if best is None else best == "ksindyc"), row

    return judge_per_cell(inp, "ksindyc_high", cells, cell)


def _paper_methods(ct: pd.DataFrame, p: str, e: str) -> pd.DataFrame:
    """The cell table's rows of kSINDYc, N3ARX and NL2SQ in one plant × excitation."""
    return ct[
        (ct["plant"] == p) & (ct["excitation"] == e) & ct["method"].isin(PAPER_METHODS)
    ]


def _best(g: pd.DataFrame) -> str | None:
    if g.empty:
        return None
    g = g.assign(_m=g["rmse"].fillna(np.inf))
    return str(g.sort_values(["_m", "method"]).iloc[0]["method"])


def _rmse_cols(g: pd.DataFrame) -> dict[str, str]:
    out = {}
    for m in PAPER_METHODS:
        r = g[g["method"] == m]
        out[f"{METHOD_LABELS[m]} RMSE"] = r["rmse_text"].iloc[0] if len(r) else "—"
    return out


def _fit_claim(
    inp: Inputs,
    key: str,
    method: str,
    cells: Callable[[pd.DataFrame], list[tuple[str, str]]],
    accurate: bool,
) -> Verdict:
    """``method`` is accurate (``accurate``: mean fit % ≥ FIT_OK) or is not, in ``cells``."""

    def cell(ct: pd.DataFrame, p: str, e: str) -> tuple[bool | None, dict[str, Any]]:
        r = _get(ct, p, e, method)
        if r is None or math.isnan(r["fit"]):
            flag = None
        else:
            flag = r["fit"] >= FIT_OK if accurate else r["fit"] < FIT_OK
        row = {
            "plant": p,
            "excitation": e,
            f"{METHOD_LABELS[method]} fit %": _fmt_fit(r),
            f"{METHOD_LABELS[method]} RMSE": "—" if r is None else r["rmse_text"],
            "holds": yes_no(flag),
        }
        return flag, row

    return judge_per_cell(inp, key, cells, cell)


def _under(excitation: str) -> Callable[[pd.DataFrame], list[tuple[str, str]]]:
    """Every claim cell of one excitation."""
    return lambda ct: [(p, e) for p, e in claim_cells(ct) if e == excitation]


def claim_n3arx_cstr_he(inp: Inputs) -> Verdict:
    cells = [(p, e) for p in ("cstr", "heat_exchanger") for e in ("step", "prbs")]
    return _fit_claim(inp, "n3arx_cstr_he", "n3arx", lambda ct: cells, False)


def claim_remark1_step(inp: Inputs) -> Verdict:
    return _fit_claim(inp, "remark1_step", "n3arx", _under("step"), False)


def claim_remark1_prbs(inp: Inputs) -> Verdict:
    return _fit_claim(inp, "remark1_prbs", "n3arx", _under("prbs"), True)


def claim_remark2_nl2sq(inp: Inputs) -> Verdict:
    classes = cell_classes(inp)

    def cells(ct: pd.DataFrame) -> list[tuple[str, str]]:
        mild_medium = ("mild", "medium")
        return [
            (p, e) for p, e in claim_cells(ct) if classes.get((p, e)) in mild_medium
        ]

    return _fit_claim(inp, "remark2_nl2sq", "nl2sq", cells, True)


#: the runs-frame column of the fit's CPU time (absent or NaN in stores that predate it)
CPU_COLUMN = "time_fit_cpu_s"


def fit_times(runs: pd.DataFrame, protocol: str) -> pd.DataFrame:
    """Per plant × excitation × method of ``protocol``'s main runs: the mean and std over
    seeds of the fit's CPU time (``cpu``) and wall time (``wall``), the number of runs
    that timed a fit (not failed: ``n_timed``) and how many of them logged CPU time
    (``n_cpu``; 0 for a store written before ``time/fit_cpu_s``)."""
    sub = main_runs(runs, protocol) if len(runs) else runs
    cols = ["plant", "excitation", "method", "cpu", "cpu_std", "wall", "wall_std"]
    if sub is None or sub.empty:
        return pd.DataFrame(columns=[*cols, "n", "n_timed", "n_cpu"])
    sub = sub.assign(_cpu=sub.get(CPU_COLUMN, math.nan))
    rows = []
    for (p, e, m), g in sub.groupby(["plant", "excitation", "method"], sort=False):
        timed = g[g["status"] != "failed"]
        cpu = timed["_cpu"].astype(float).dropna()
        wall = timed["time_fit_s"].astype(float).dropna()
        rows.append(
            {
                "plant": p,
                "excitation": e,
                "method": m,
                "cpu": float(cpu.mean()) if len(cpu) else math.nan,
                "cpu_std": float(cpu.std(ddof=1)) if len(cpu) > 1 else 0.0,
                "wall": float(wall.mean()) if len(wall) else math.nan,
                "wall_std": float(wall.std(ddof=1)) if len(wall) > 1 else 0.0,
                "n": len(g),
                "n_timed": len(timed),
                "n_cpu": len(cpu),
            }
        )
    return pd.DataFrame(rows)


def _fmt_time(r: pd.Series | None, col: str) -> str:
    """Mean ± std of a fit time over seeds; "not available" where none was logged."""
    if r is None:
        return "—"
    if r["n_timed"] == 0:
        return "failed"
    if col == "cpu" and r["n_cpu"] < r["n_timed"]:
        return "not available"
    if r["n_timed"] > 1:
        return f"{r[col]:.3g} ± {r[col + '_std']:.2g} s"
    return f"{r[col]:.3g} s"


def _time_cell(
    t: pd.DataFrame, p: str, e: str, method: str, fastest: bool
) -> tuple[bool | str | None, bool, dict[str, Any]]:
    """One cell of a timing claim: whether it holds on CPU time (:data:`TIE` within the
    margin, None: undecided), whether a method lacks CPU time there, and the evidence
    row. The cell holds when ``method`` is clearly faster (``fastest``) or slower than
    every other method (:func:`~nlsysid.replication.rules.time_order`), fails when some
    other method is clearly on its side, and ties otherwise."""
    g = t[(t["plant"] == p) & (t["excitation"] == e)]
    rs = {m: _get(g, p, e, m) for m in PAPER_METHODS}
    known = all(r is not None and r["n_timed"] > 0 for r in rs.values())
    no_cpu = known and any(r["n_cpu"] < r["n_timed"] for r in rs.values())
    flag: bool | str | None = None
    if known and not no_cpu:
        me = rs[method]
        sign = -1 if fastest else 1
        orders = [
            sign * time_order(me["cpu"], me["cpu_std"], r["cpu"], r["cpu_std"])
            for m, r in rs.items()
            if m != method
        ]
        flag = TIE
        if all(o > 0 for o in orders):
            flag = True
        elif any(o < 0 for o in orders):
            flag = False
    row: dict[str, Any] = {"plant": p, "excitation": e}
    for m, r in rs.items():
        row[f"{METHOD_LABELS[m]} fit CPU"] = _fmt_time(r, "cpu")
    for m, r in rs.items():
        row[f"{METHOD_LABELS[m]} fit wall"] = _fmt_time(r, "wall")
    row["holds"] = "not available" if no_cpu else (TIE if flag == TIE else yes_no(flag))
    return flag, no_cpu, row


#: how a timing cell is decided, added to the rule of claims.yaml
_TIME_MARGIN_RULE = (
    " A cell is decided only when the CPU times differ by more than a factor "
    f"{TIME_FACTOR:g} and by more than the sum of their seed spreads (std over seeds); "
    "otherwise it is a tie and does not count. The claim holds when every decided cell "
    "holds."
)


def _time_claim(inp: Inputs, key: str, method: str, fastest: bool) -> Verdict:
    """``method``'s mean CPU time of the fit is clearly below (``fastest``) or above
    every other paper method's in every decided cell (cells within the margin tie and
    do not count). Wall time is reported beside it but does not decide: it counts
    whatever else the machine ran. Runs without CPU time (a store that predates
    ``time/fit_cpu_s``) leave the claim "not testable", saying so."""
    v = new_verdict(key)
    v.rule += _TIME_MARGIN_RULE
    note = " (CPU time of our Python implementations on this machine, not the paper's MATLAB)"

    def judge(ct: pd.DataFrame, pr: str) -> tuple[str, str, pd.DataFrame]:
        t = fit_times(inp.runs, pr)
        out = [_time_cell(t, p, e, method, fastest) for p, e in claim_cells(ct)]
        flags = [f for f, _, _ in out]
        rows = [r for _, _, r in out]
        n_off = sum(n for _, n, _ in out)
        if n_off:
            why = (
                f"CPU fit time not available in {n_off} of {len(out)} cells (runs "
                "logged before time/fit_cpu_s; rerun the sweep); wall time is shown "
                "but does not decide"
            )
            return "not testable", why, pd.DataFrame(rows)
        verdict, why = judge_decided(flags)
        return verdict, why + note, pd.DataFrame(rows)

    v.verdicts, v.why, v.evidence = per_protocol(inp, judge)
    return v


def claim_remark1_time(inp: Inputs) -> Verdict:
    return _time_claim(inp, "remark1_time", "n3arx", fastest=False)


def claim_remark3_time(inp: Inputs) -> Verdict:
    return _time_claim(inp, "remark3_time", "ksindyc", fastest=True)


def claim_fewer_terms(inp: Inputs) -> Verdict:
    def cell(ct: pd.DataFrame, p: str, e: str) -> tuple[bool | None, dict[str, Any]]:
        k, s = _get(ct, p, e, "ksindyc"), _get(ct, p, e, "sindyc")
        flag = None if k is None or s is None else bool(k["terms"] < s["terms"])
        row = {
            "plant": p,
            "excitation": e,
            "kSINDYc terms": _fmt_spread(k, "terms"),
            "SINDYc terms": _fmt_spread(s, "terms"),
            "kSINDYc RMSE": "—" if k is None else k["rmse_text"],
            "SINDYc RMSE": "—" if s is None else s["rmse_text"],
            "holds": yes_no(flag),
        }
        return flag, row

    return judge_per_cell(inp, "fewer_terms", claim_cells, cell)


def claim_class_map(inp: Inputs) -> Verdict:
    classes = cell_classes(inp)

    def cell(ct: pd.DataFrame, p: str, e: str) -> tuple[bool | None, dict[str, Any]]:
        g = _paper_methods(ct, p, e)
        best, cls = _best(g), classes.get((p, e))
        want = CLASS_TO_METHOD.get(cls) if cls else None
        row = {
            "plant": p,
            "excitation": e,
            "our class": cls or "—",
            "map says": METHOD_LABELS.get(want, "—"),
            "our best": METHOD_LABELS.get(best, "—"),
            **_rmse_cols(g),
        }
        return (None if best is None or want is None else best == want), row

    return judge_per_cell(inp, "class_map", claim_cells, cell)


def claim_n3arx_trails(inp: Inputs) -> Verdict:
    def cell(ct: pd.DataFrame, p: str, e: str) -> tuple[bool | None, dict[str, Any]]:
        g = _paper_methods(ct, p, e)
        r = {m: g[g["method"] == m]["rmse"] for m in PAPER_METHODS}
        if any(x.empty for x in r.values()):
            flag = None
        else:
            n, k, s = (float(r[m].iloc[0]) for m in ("n3arx", "ksindyc", "nl2sq"))
            flag = bool(n > k and n > s)
        return flag, {
            "plant": p,
            "excitation": e,
            **_rmse_cols(g),
            "holds": yes_no(flag),
        }

    return judge_per_cell(inp, "n3arx_trails", claim_cells, cell)


def claim_remark2_knowledge(inp: Inputs) -> Verdict:
    """Judged on the grey-box mismatch runs (:mod:`.mismatch`)."""
    return mismatch.claim_remark2_knowledge(mismatch.table(inp.runs))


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
