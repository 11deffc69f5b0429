"""Tables 5-6 against the printed ones: the four agreement rules and their verdicts.

A row of Table 5 (step) or Table 6 (PRBS) has four cells, each compared with the printed
value by one rule fixed before any run:

* operating point - every printed coordinate within :data:`OP_RTOL` (1 %) of ours;
* Δ0 - within :data:`DELTA0_RTOL` (10 %, ``canm.VALUE_RTOL``) of the printed value;
* class of nonlinearity - the same Eq. 8 class;
* best method - the same one of kSINDYc, N3ARX, NL2SQ.

Each rule gives True, False or None (nothing to compare: the paper prints no value, or
we have no runs); :func:`verdict_of` turns that into the report's verdict word.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

from nlsysid.canm import VALUE_RTOL
from nlsysid.replication.labels import (
    METHOD_LABELS,
    PLANT_LABELS,
    PROTOCOLS,
    method_label,
    protocol_key,
    protocol_suffix,
    protocol_title,
)

#: operating point: every printed coordinate within this relative distance of ours
OP_RTOL = 0.01
#: Δ0: within this relative distance of the printed value
DELTA0_RTOL = VALUE_RTOL


def operating_point_agrees(
    ours: Sequence[float], printed: Sequence[float], rtol: float = OP_RTOL
) -> bool | None:
    """Every printed coordinate ``b`` has ``|a - b| <= rtol |b|`` with our ``a``; None
    when the paper prints no operating point."""
    if not printed:
        return None
    return bool(
        all(abs(a - b) <= rtol * abs(b) for a, b in zip(ours, printed, strict=True))
    )


def delta0_agrees(
    ours: float, printed: float, rtol: float = DELTA0_RTOL
) -> bool | None:
    """``|Δ0 - Δ0_paper| <= rtol Δ0_paper``; None when the paper prints no Δ0 (NaN)."""
    if not math.isfinite(printed):
        return None
    return bool(abs(ours - printed) <= rtol * printed)


def same_class(ours: str, printed: str | None) -> bool | None:
    """Our Eq. 8 class is the printed one; None when the paper prints none."""
    return ours == printed if printed else None


def same_best(ours: str | None, printed: str | None) -> bool | None:
    """Our best method is the printed one; None when we have no runs of the cell."""
    return None if ours is None else ours == printed


CELL_NAMES = (
    ("op_agree", "operating point"),
    ("delta0_agree", "Δ0"),
    ("level_agree", "class of NL"),
    ("best_agree", "best method"),
)


def verdict_of(flag: Any) -> str:
    """The verdict word of one agreement flag (True, False, None; read back from CSV
    also ``"True"``/``"False"`` and NaN)."""
    if flag is None or (isinstance(flag, float) and math.isnan(flag)):
        return "not testable"
    if isinstance(flag, str):
        flag = flag.strip().lower() == "true"
    return "replicated" if bool(flag) else "not replicated"


def table56_verdicts(table56: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """One row per cell of Tables 5-6: ours under every protocol, the paper's, verdicts.

    ``table56`` maps ``"step"``/``"prbs"`` to :func:`~nlsysid.replication.tables.table56`.
    Columns ``table, process, cell``, per protocol ``ours (<title>)``, ``paper``, per
    protocol ``verdict (<title>)`` (:func:`~.labels.protocol_title`), ``rule``. The
    operating point, Δ0 and class do not depend on the protocol: one value for all.
    """
    rows = []
    for exc, t in table56.items():
        tname = "Table 5" if exc == "step" else "Table 6"
        for _, r in t.iterrows():
            for name, ours, pap, flags, rule in _cells(r):
                row = {
                    "table": tname,
                    "process": PLANT_LABELS.get(r["plant"], r["plant"]),
                }
                row["cell"] = name
                row.update(
                    {f"ours ({protocol_title(pr)})": ours[pr] for pr in PROTOCOLS}
                )
                row["paper"] = pap
                row.update(
                    {
                        f"verdict ({protocol_title(pr)})": verdict_of(flags[pr])
                        for pr in PROTOCOLS
                    }
                )
                row["rule"] = rule
                rows.append(row)
    return pd.DataFrame(rows)


def _cells(r: pd.Series) -> list[tuple[str, dict, str, dict, str]]:
    """The four cells of one row of Tables 5-6: ``(name, ours per protocol, paper's,
    agreement flag per protocol, rule)``."""
    op_o = ", ".join(f"{v:.4g}" for v in json.loads(r["op_ours"]))
    op_p = ", ".join(f"{v:g}" for v in json.loads(r["op_paper"]))
    d0 = f"{r['delta0']:.4g} ± {r['delta0_std']:.2g} (n={int(r['n_seeds'])})"
    same = "same (independent of the protocol)"

    def fixed(name: str, ours: str, paper: str, flag: Any, rule: str) -> tuple:
        text = {pr: ours if pr == PROTOCOLS[0] else same for pr in PROTOCOLS}
        return name, text, paper, dict.fromkeys(PROTOCOLS, flag), rule

    best = {
        pr: f"{method_label(r.get(f'best_{protocol_key(pr)}'))} "
        f"({_wins(r.get(f'wins_{protocol_key(pr)}'))})"
        for pr in PROTOCOLS
    }
    agree = {pr: r.get(f"best_agree{protocol_suffix(pr)}") for pr in PROTOCOLS}
    return [
        fixed(
            "operating point",
            f"({op_o})",
            f"({op_p})",
            r["op_agree"],
            f"every coordinate within {OP_RTOL:.0%}",
        ),
        fixed(
            "Δ0",
            d0,
            f"{r['delta0_paper']:g}",
            r["delta0_agree"],
            "within 10 % of the printed value",
        ),
        fixed(
            "class of NL",
            f"{r['level']} (seeds: {r['levels']})",
            str(r["level_paper"]),
            r["level_agree"],
            "same Eq. 8 class",
        ),
        (
            "best method",
            best,
            method_label(r["best_paper"]),
            agree,
            "lowest mean test RMSE of kSINDYc, N3ARX, NL2SQ",
        ),
    ]


def _wins(s: Any) -> str:
    if not isinstance(s, str) or not s:
        return "no runs"
    w = json.loads(s)
    if not w:
        return "no runs"
    return (
        "best on "
        + ", ".join(f"{METHOD_LABELS.get(m, m)} {k}" for m, k in w.items())
        + " seeds"
    )


def table56_rows(table56: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """A verdict per row of Tables 5-6: replicated when its class and its best method
    both agree (the row's two claims); Δ0 and the operating point are reported."""
    rows = []
    for exc, t in table56.items():
        for _, r in t.iterrows():
            row = {
                "table": "Table 5" if exc == "step" else "Table 6",
                "process": PLANT_LABELS.get(r["plant"], r["plant"]),
            }
            for pr in PROTOCOLS:
                col = f"best_agree{protocol_suffix(pr)}"
                cls, best = verdict_of(r["level_agree"]), verdict_of(r.get(col))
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
