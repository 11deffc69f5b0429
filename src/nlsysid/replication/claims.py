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

import numpy as np
import pandas as pd

from nlsysid.methods import PAPER_METHODS
from nlsysid.replication import paper
from nlsysid.replication.data_claims import (
    claim_remark1_data,
    claim_remark2_data,
    claim_remark3_data,
)
from nlsysid.replication.inputs import Inputs
from nlsysid.replication.labels import METHOD_LABELS, PROTOCOLS, plant_order
from nlsysid.replication.rules import (
    FIT_OK,
    Verdict,
    cell_classes,
    claim_cells,
    judge_cells,
    per_protocol,
    yes_no,
)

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
            for p, e in claim_cells(ct)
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
                    "best": METHOD_LABELS.get(best, best),
                }
            )
        verdict, why = judge_cells(flags)
        return verdict, why, pd.DataFrame(rows)

    v.verdicts, v.why, v.evidence = per_protocol(inp, judge)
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
        out[f"{METHOD_LABELS[m]} RMSE"] = r["rmse_text"].iloc[0] if len(r) else "—"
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
                    f"{METHOD_LABELS[method]} fit %": _fmt_fit(r),
                    f"{METHOD_LABELS[method]} RMSE": "—"
                    if r is None
                    else r["rmse_text"],
                    "holds": yes_no(flags[-1]),
                }
            )
        verdict, why = judge_cells(flags)
        return verdict, why, pd.DataFrame(rows)

    v.verdicts, v.why, v.evidence = per_protocol(inp, judge)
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
        lambda ct: [(p, e) for p, e in claim_cells(ct) if e == "step"],
        lambda f: f < FIT_OK,
        f"On every plant N3ARX's mean step test fit % is below {FIT_OK:g}.",
    )


def claim_remark1_prbs(inp: Inputs) -> Verdict:
    return _fit_claim(
        inp,
        "Remark 1 / §4.2: N3ARX predicts the PRBS response of all the examples with an acceptable RMSE",
        "Remark 1, §4.2",
        "n3arx",
        lambda ct: [(p, e) for p, e in claim_cells(ct) if e == "prbs"],
        lambda f: f >= FIT_OK,
        f"On every plant N3ARX's mean PRBS test fit % is at least {FIT_OK:g}.",
    )


def claim_remark2_nl2sq(inp: Inputs) -> Verdict:
    classes = cell_classes(inp)
    return _fit_claim(
        inp,
        "Remark 2: NL2SQ is satisfactory for mild and medium nonlinear systems",
        "Remark 2",
        "nl2sq",
        lambda ct: [
            (p, e)
            for p, e in claim_cells(ct)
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
        for p, e in claim_cells(ct):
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
                        f"{METHOD_LABELS[m]} fit time": _fmt_time(r)
                        for m, r in rs.items()
                    },
                    "holds": yes_no(flags[-1]),
                }
            )
        verdict, why = judge_cells(flags)
        return (
            verdict,
            why
            + " (our Python implementations on this machine, not the paper's MATLAB)",
            pd.DataFrame(rows),
        )

    v.verdicts, v.why, v.evidence = per_protocol(inp, judge)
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
        for p, e in claim_cells(ct):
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
                    "holds": yes_no(flags[-1]),
                }
            )
        verdict, why = judge_cells(flags)
        return verdict, why, pd.DataFrame(rows)

    v.verdicts, v.why, v.evidence = per_protocol(inp, judge)
    return v


def claim_class_map(inp: Inputs) -> Verdict:
    classes = cell_classes(inp)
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
        for p, e in claim_cells(ct):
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
                    "map says": METHOD_LABELS.get(want, "—"),
                    "our best": METHOD_LABELS.get(best, "—"),
                    **_rmse_cols(g),
                }
            )
        verdict, why = judge_cells(flags)
        return verdict, why, pd.DataFrame(rows)

    v.verdicts, v.why, v.evidence = per_protocol(inp, judge)
    return v


def claim_n3arx_trails(inp: Inputs) -> Verdict:
    rule = "In every plant × excitation cell N3ARX's mean test RMSE exceeds both kSINDYc's and NL2SQ's."
    v = Verdict("N3ARX trails kSINDYc and NL2SQ in RMSE", "§4.2", rule)

    def judge(ct: pd.DataFrame, pr: str) -> tuple[str, str, pd.DataFrame]:
        rows, flags = [], []
        for p, e in claim_cells(ct):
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
                    "holds": yes_no(flags[-1]),
                }
            )
        verdict, why = judge_cells(flags)
        return verdict, why, pd.DataFrame(rows)

    v.verdicts, v.why, v.evidence = per_protocol(inp, judge)
    return v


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
