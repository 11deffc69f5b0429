"""Continuous bioreactor (chemostat) with Haldane kinetics (paper Eqs. 43-46)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nlsysid.plants.base import KeyTerm, Plant, param


def haldane(x: NDArray, u: NDArray, plant: Bioreactor) -> NDArray:
    """Key term ``S / (Km + S + K1 S^2)`` (Table 3 prints ``mu_max/(K1 S)``; decoded as the
    Haldane fraction, plants.md §0, with the known ``Km`` and ``K1``)."""
    s = x[:, 1]
    return s / (plant.Km + s + plant.K1 * s**2)


@dataclass(frozen=True, kw_only=True)
class Bioreactor(Plant):
    """Chemostat with substrate-inhibited (Haldane) growth; biomass ``X`` is measured.

    Notes
    -----
    Paper Eqs. 43-46 (time in h)::

        dX/dt = (mu(S) - D) X
        dS/dt = -mu(S) X / Yxs + D (Sin - S)
        mu(S) = mu_max S / (Km + S + K1 S^2)

    The paper calls it fed-batch; the equations are a constant-volume chemostat. The run
    starts from the ``D = 0.30`` steady state (1.5302, 0.1746), the paper's initial point,
    and steps to ``u_nom = 0.27 1/h`` (X -> 1.5468, S -> 0.1330; the paper's S = 0.138 is off
    the steady-state line). Parameters *recalled* (Henson & Seborg 1992), checked by
    simulation (plants.md §4). State order (X, S) follows Table 3's library.

    References
    ----------
    Henson & Seborg, "Nonlinear control strategies for continuous fermenters",
    Chem. Eng. Sci. 47 (1992) 821; Bequette, *Process Control* (2003).
    """

    name: ClassVar[str] = "bioreactor"
    state_names: ClassVar[tuple[str, ...]] = ("X", "S")
    state_units: ClassVar[tuple[str, ...]] = ("g/l", "g/l")
    input_names: ClassVar[tuple[str, ...]] = ("D",)
    input_units: ClassVar[tuple[str, ...]] = ("1/h",)
    output_states: ClassVar[tuple[int, ...]] = (0,)
    time_unit: ClassVar[str] = "h"
    citation: ClassVar[str] = "Henson & Seborg, Chem. Eng. Sci. 47 (1992) 821"
    key_terms: ClassVar[tuple[KeyTerm, ...]] = (
        KeyTerm("mu(S)", haldane, "Haldane fraction S/(Km+S+K1 S^2)"),
    )
    #: Table 3: [k_nl, u, X, S, X^2, S^2, SX, Su, Xu]; the growth term enters as X*k_nl
    library_terms: ClassVar[tuple[str, ...]] = ("k", "u", "x", "xx", "xu", "xk")
    greybox_params: ClassVar[tuple[str, ...]] = ("mu_max", "Km", "K1")
    analytic_params: ClassVar[tuple[str, ...]] = ("mu_max", "Km", "K1", "Yxs", "Sin")
    state_scale: ClassVar[tuple[float, ...]] = (1.5, 0.2)

    mu_max: float = param(
        0.53,
        unit="1/h",
        provenance="recalled",
        bounds=(0, math.inf),
        doc="maximum specific growth rate",
    )
    Km: float = param(
        0.12,
        unit="g/l",
        provenance="recalled",
        bounds=(0, math.inf),
        doc="saturation constant",
    )
    K1: float = param(
        0.4545,
        unit="l/g",
        provenance="recalled",
        bounds=(0, math.inf),
        doc="substrate inhibition constant",
    )
    Yxs: float = param(
        0.4,
        unit="g/g",
        provenance="recalled",
        bounds=(0, math.inf),
        doc="biomass yield",
    )
    Sin: float = param(
        4.0,
        unit="g/l",
        provenance="recalled",
        bounds=(0, math.inf),
        doc="feed substrate concentration",
    )

    x0: tuple[float, ...] = (1.5302, 0.1746)
    u_init: tuple[float, ...] = (0.30,)
    u_nom: tuple[float, ...] = (0.27,)
    prbs_range: tuple[float, float] = (0.1, 0.3)
    u_bounds: tuple[float, float] = (0.0, 0.6)
    dt: float = 0.02
    horizon: float = 30.0
    prbs_period: float = 1.0

    def mu(self, s: float) -> float:
        return self.mu_max * s / (self.Km + s + self.K1 * s * s)

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        bx, s = x[0], x[1]
        d = u[0]
        m = self.mu(s)
        return np.array([(m - d) * bx, -m * bx / self.Yxs + d * (self.Sin - s)])

    def rhs_param_derivative(
        self, x: NDArray, u: NDArray, f0: NDArray, names: Sequence[str]
    ) -> NDArray:
        """Analytic ``df/dtheta``; the growth rate ``mu(S) = mu_max S / (Km + S + K1 S^2)``
        enters as ``mu X`` and ``-mu X / Yxs``."""
        bx, s = float(x[0]), float(x[1])
        den = self.Km + s + self.K1 * s * s
        out = np.zeros((2, len(names)))
        for j, name in enumerate(names):
            if name in ("mu_max", "Km", "K1"):
                if name == "mu_max":
                    dm = s / den
                elif name == "Km":
                    dm = -self.mu_max * s / den**2
                else:
                    dm = -self.mu_max * s**3 / den**2
                out[0, j], out[1, j] = dm * bx, -dm * bx / self.Yxs
            elif name == "Yxs":
                out[1, j] = self.mu(s) * bx / self.Yxs**2
            elif name == "Sin":
                out[1, j] = float(u[0])
            else:
                return super().rhs_param_derivative(x, u, f0, names)
        return out

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        bx, s = float(x[0]), float(x[1])
        d = float(u[0])
        den = self.Km + s + self.K1 * s * s
        m = self.mu_max * s / den
        dm = self.mu_max * (self.Km - self.K1 * s * s) / den**2
        jx = np.array([[m - d, dm * bx], [-m / self.Yxs, -dm * bx / self.Yxs - d]])
        ju = np.array([[-bx], [self.Sin - s]])
        return jx, ju
