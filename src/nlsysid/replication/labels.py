"""Names and orders of the paper's plants, methods, excitations and figures.

Every table, figure and the report show plants, methods and excitations under the paper's
labels and in its order; this module is where those live.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

from nlsysid.canm.options import MEDIUM_MAX, MILD_MAX
from nlsysid.methods import PAPER_METHODS
from nlsysid.plants import PAPER_PLANTS

#: (plant, excitation) -> the paper's figure number (Figs. 2-11)
FIGURES: dict[tuple[str, str], int] = {
    (p, e): 2 + 2 * i + j
    for i, p in enumerate(PAPER_PLANTS)
    for j, e in enumerate(("step", "prbs"))
}
#: excitation -> the RMSE-Δ0 figure number (Figs. 12-13)
DELTA0_FIGURES = {"step": 12, "prbs": 13}
#: the evaluation protocols, each judged separately (paper: random 70/30 of one record;
#: holdout: a fresh excitation; realistic: holdout with measurement noise)
PROTOCOLS = ("paper", "holdout", "realistic")
#: the protocols whose records carry their own measurement noise (``protocol.snr_db``):
#: their main runs are the noisy ones, and the noise ablation is not about them
NOISY_PROTOCOLS = ("realistic",)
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
#: Δ0 class limits (Eq. 8), for the figures
CLASS_LIMITS = (MILD_MAX, MEDIUM_MAX)


def method_order(methods: Iterable[str]) -> list[str]:
    """The paper's three methods first, then SINDYc, then any other, sorted."""
    present = set(methods)
    head = [m for m in (*PAPER_METHODS, "sindyc") if m in present]
    return head + sorted(present - set(head))


def plant_order(plants: Iterable[str]) -> list[str]:
    """The paper's five plants in its order, then any other, sorted."""
    present = set(plants)
    return [p for p in PAPER_PLANTS if p in present] + sorted(
        present - set(PAPER_PLANTS)
    )


def method_label(m: Any) -> str:
    """The paper's name of a method; a dash where there is none (None, NaN)."""
    return (
        "—"
        if m is None or (isinstance(m, float) and math.isnan(m))
        else METHOD_LABELS.get(m, m)
    )


def protocol_suffix(protocol: str) -> str:
    """The file-name suffix of a protocol's tables and figures (``table4`` for the paper
    protocol, ``table4_holdout``, ``fig12_rmse_delta0_step_realistic``) and of its
    agreement column (``best_agree``, ``best_agree_holdout``)."""
    return "" if protocol == "paper" else f"_{protocol}"


def protocol_key(protocol: str) -> str:
    """The column-name part of a protocol in Tables 5-6 (``best_paper_protocol``,
    ``wins_holdout``): ``paper`` alone would read as the paper's own value."""
    return "paper_protocol" if protocol == "paper" else protocol


def protocol_title(protocol: str) -> str:
    """A protocol in a column heading: ``verdict (paper protocol)``, ``(holdout)``."""
    return protocol_key(protocol).replace("_", " ")


def table4_stem(protocol: str) -> str:
    """The file stem of a protocol's Table 4 (``table4``, ``table4_holdout`` ...)."""
    return "table4" + protocol_suffix(protocol)


def snr_label(f: float) -> str:
    """An SNR in dB (inf: no noise): a column of the noise table, a part of a regime's
    name."""
    return "noise-free" if math.isinf(f) else f"{f:g} dB"
