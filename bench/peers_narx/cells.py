"""The cells of the NARX peer studies, their data and the common score."""

from __future__ import annotations

import numpy as np

import nlsysid
from bench import harness
from nlsysid import protocols
from nlsysid.metrics import evaluate
from nlsysid.signals import PRBS, Step

#: the step time of the "step inside the record" cells, as a fraction of the record
INSIDE = 0.25
#: their excitation label
STEP_INSIDE = f"step@{INSIDE:.0%}"


def paper_cells() -> list[tuple[str, str]]:
    """The paper's cells: every paper plant x (step, prbs)."""
    return [(p, e) for p in nlsysid.plants.PAPER_PLANTS for e in ("step", "prbs")]


def step_inside_cells() -> list[tuple[str, str]]:
    """The step-inside cells: the paper plants whose step changes the input."""
    return [
        (p, STEP_INSIDE)
        for p in nlsysid.plants.PAPER_PLANTS
        if len(set(Step().levels(nlsysid.plants.get(p)))) == 2
    ]


def holdout(name: str, excitation: str, seed: int = 0) -> protocols.Split:
    """Training and test records of a cell (``excitation``: step, prbs or STEP_INSIDE):
    the holdout split of an experiment job at ``seed`` (a step is tested at another
    level, a PRBS on a fresh realisation)."""
    exc = {
        "prbs": PRBS(),
        "step": Step(),
        STEP_INSIDE: Step(t_step_fraction=INSIDE),
    }[excitation]
    return harness.split(name, exc, "holdout", seed)


def score(split: protocols.Split, y_pred: np.ndarray, window: int) -> float:
    """Free-run test RMSE on the common window; a non-finite prediction scores inf."""
    if y_pred.shape != split.test.y.shape:
        return np.inf
    with np.errstate(all="ignore"):
        r = evaluate(split.test.y, y_pred, split.test_mask, n_warmup=window)["rmse"]
    return r if np.isfinite(r) else np.inf


def cells_of(recs: list[dict]) -> str:
    """``plant/excitation`` of each record, comma-separated."""
    return ", ".join(f"{r['plant']}/{r['excitation']}" for r in recs)
