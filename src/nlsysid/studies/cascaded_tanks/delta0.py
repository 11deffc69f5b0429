"""Δ0 (CANM) of the fitted Cascaded Tanks grey-box plant around its operating point.

The operating point is the steady state under the estimation record's mean input, with a
step to it from one standard deviation below, a PRBS over mean ± one standard deviation,
and the estimation record's own input.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from nlsysid import canm
from nlsysid.data import Trajectory
from nlsysid.plants.cascaded_tanks import CascadedTanks
from nlsysid.signals import PRBS, Excitation, Step


@dataclass(frozen=True, kw_only=True)
class RecordedInput(Excitation):
    """A measured input record as an excitation (Δ0 under the benchmark's own input)."""

    name: ClassVar[str] = "recorded"
    values: tuple[float, ...] = ()

    def sample(
        self, t: NDArray, *, plant: Any = None, rng: np.random.Generator | None = None
    ) -> NDArray:
        """The recorded samples (the grid must have as many points)."""
        if len(t) != len(self.values):
            raise ValueError(
                f"recorded input has {len(self.values)} samples, the grid {len(t)}"
            )
        return np.asarray(self.values, dtype=float)[:, None]


def greybox_delta0(
    plant: CascadedTanks, train: Trajectory, x0: NDArray
) -> dict[str, Any]:
    """Δ0 (CANM, default reading) of the fitted grey-box plant around its operating point.

    The operating point is the steady state under the estimation record's mean input
    ``u_m``; ``s`` is the input's standard deviation. Three excitations: a step ``u_m - s
    -> u_m`` from rest, a PRBS on ``[u_m - s, u_m + s]`` (clock 200 s, seed 0), and the
    estimation record's own input from the estimated initial state (window: the record).
    """
    u = train.u[:, 0]
    um, us = float(u.mean()), float(u.std())
    base = plant.replace(
        u_init=(um - us,),
        u_nom=(um,),
        prbs_range=(um - us, um + us),
        x0=tuple(map(float, plant.steady_state([um - us]))),
        dt=train.dt,
        horizon=float(train.t[-1] - train.t[0]),
    )
    out: dict[str, Any] = {
        "operating_input": um,
        "operating_state": base.steady_state([um]).tolist(),
    }
    runs = {
        "step": (base, Step()),
        "prbs": (base, PRBS()),
        "recorded": (
            base.replace(
                x0=tuple(map(float, x0)), prbs_range=(float(u.min()), float(u.max()))
            ),
            RecordedInput(values=tuple(map(float, u))),
        ),
    }
    for key, (p, exc) in runs.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = canm.delta0(p, exc, seed=0)
        out[key] = {
            "delta0": float(r.delta0),
            "class": r.level,
            "case": r.case,
            "t_f": float(r.t_f),
        }
    out["delta0"] = out["step"]["delta0"]
    out["class"] = out["step"]["class"]
    return out
