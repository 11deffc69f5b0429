"""Binary distillation column, LV configuration, 9 stages (paper Eqs. 47-52, corrected).

:class:`BequetteColumn` holds the column's equations and parameters whatever its inputs;
:class:`DistillationColumn` is the paper's plant (reflux ``L`` in, ``xD`` out, boil-up ``V``
a parameter) and :class:`~nlsysid.plants.distillation_lv.DistillationLV` the 2x2 one
(``L`` and ``V`` in, ``xD`` and ``xB`` out).
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nlsysid.plants.base import KeyTerm, Plant, param

NS = 9  # stages: 1 = condenser, NS = reboiler
NF = 5  # feed stage (derived: only the middle stage gives xB = 0.2225)


def vle(x: NDArray, u: NDArray, plant: BequetteColumn) -> NDArray:
    """Key terms ``y_i = alpha x_i / (1 + (alpha - 1) x_i)`` for every stage (Table 3 prints
    ``xx/(1+(x-1)^x)``: decoded as constant-relative-volatility equilibrium)."""
    a = plant.alpha
    return a * x / (1.0 + (a - 1.0) * x)


@dataclass(frozen=True, kw_only=True)
class BequetteColumn(Plant):
    """The 9-stage column of paper Eqs. 47-52 (corrected), whatever its inputs.

    Notes
    -----
    Constant molar overflow, constant holdups, no vapour holdup; ``L_R = L``,
    ``L_S = L + qF F``, ``V_S = V``, ``V_R = V + (1 - qF) F``, ``D = V_R - L``,
    ``B = L_S - V_S``::

        M_D dx1/dt  = V_R (y2 - x1)                                  (Eq. 47, corrected)
        M_T dxi/dt  = L_R x_{i-1} + V_R y_{i+1} - L_R x_i - V_R y_i      i = 2..NF-1
        M_T dxNF/dt = L_R x_{NF-1} + V_S y_{NF+1} + F zF - L_S x_NF - V_R y_NF
        M_T dxi/dt  = L_S x_{i-1} + V_S y_{i+1} - L_S x_i - V_S y_i      i = NF+1..NS-1
        M_B dxNS/dt = L_S x_{NS-1} - B x_NS - V_S y_NS

    A subclass says where ``L`` and ``V`` come from (:meth:`reflux_boilup`), its inputs,
    outputs and operating data. **Typo corrected**: Eq. 47 prints ``V_R (y2 - y1)``, which
    drives ``xD -> 0.302``. The feed stage uses ``V_S y_{NF+1}`` (identical to the printed
    ``V_R`` for ``qF = 1``). **Initial state**: the printed (0.005, 1.05) is unphysical
    (x > 1); the column starts from a uniform profile ``x = zF = 0.5`` (a column filled
    with feed), a deviation.

    References
    ----------
    B. W. Bequette, ``dist_dyn.m`` (1997) and *Process Control: Modeling, Design and
    Simulation*, Prentice Hall (2003).
    """

    state_names: ClassVar[tuple[str, ...]] = tuple(f"x{i}" for i in range(1, NS + 1))
    state_units: ClassVar[tuple[str, ...]] = ("mol frac",) * NS
    time_unit: ClassVar[str] = "min"
    citation: ClassVar[str] = "Bequette, dist_dyn.m (1997); Process Control (2003)"
    key_terms: ClassVar[tuple[KeyTerm, ...]] = (KeyTerm("y{i}", vle, "stage vapour"),)
    #: Table 3: [k_nl, u, x_i, x_i^2, x_i u] plus a bias (the feed F zF)
    library_terms: ClassVar[tuple[str, ...]] = ("1", "k", "u", "x", "x2", "xu")
    greybox_params: ClassVar[tuple[str, ...]] = ("alpha",)
    analytic_params: ClassVar[tuple[str, ...]] = ("alpha", "MD", "MT", "MB")
    state_scale: ClassVar[tuple[float, ...]] = (0.5,) * NS

    alpha: float = param(
        1.5,
        unit="-",
        provenance="sourced",
        bounds=(1.0, math.inf),
        doc="relative volatility (Bequette default)",
    )
    F: float = param(
        1.0,
        unit="kmol/min",
        provenance="sourced",
        bounds=(0, math.inf),
        doc="feed flow",
    )
    zF: float = param(
        0.5,
        unit="mol frac",
        provenance="sourced",
        bounds=(0, 1),
        doc="feed composition",
    )
    qF: float = param(
        1.0,
        unit="-",
        provenance="sourced",
        bounds=(-math.inf, math.inf),
        doc="feed quality (1 = saturated liquid)",
    )
    MD: float = param(
        5.0,
        unit="kmol",
        provenance="sourced",
        bounds=(0, math.inf),
        doc="reflux-drum holdup",
    )
    MB: float = param(
        5.0,
        unit="kmol",
        provenance="sourced",
        bounds=(0, math.inf),
        doc="reboiler holdup",
    )
    MT: float = param(
        0.5, unit="kmol", provenance="sourced", bounds=(0, math.inf), doc="tray holdup"
    )

    x0: tuple[float, ...] = (0.5,) * NS
    dt: float = 0.1
    horizon: float = 100.0

    @abstractmethod
    def reflux_boilup(self, u: NDArray) -> tuple[float, float]:
        """``(L, V)``: reflux and boil-up under the input ``u`` (inputs or parameters)."""

    def _flows(self, u: NDArray) -> tuple[float, float, float, float, float]:
        lr, v = self.reflux_boilup(u)
        ls = lr + self.qF * self.F
        vs = v
        vr = v + (1.0 - self.qF) * self.F
        b = ls - vs
        return lr, ls, vs, vr, b

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        lr, ls, vs, vr, b = self._flows(u)
        a = self.alpha
        y = a * x / (1.0 + (a - 1.0) * x)
        dx = np.empty(NS)
        f = NF - 1  # 0-based feed stage
        dx[0] = vr * (y[1] - x[0]) / self.MD
        for i in range(1, NS - 1):
            if i < f:
                dx[i] = lr * x[i - 1] + vr * y[i + 1] - lr * x[i] - vr * y[i]
            elif i == f:
                dx[i] = (
                    lr * x[i - 1]
                    + vs * y[i + 1]
                    + self.F * self.zF
                    - ls * x[i]
                    - vr * y[i]
                )
            else:
                dx[i] = ls * x[i - 1] + vs * y[i + 1] - ls * x[i] - vs * y[i]
            dx[i] /= self.MT
        dx[-1] = (ls * x[-2] - b * x[-1] - vs * y[-1]) / self.MB
        return dx

    def rhs_param_derivative(
        self, x: NDArray, u: NDArray, f0: NDArray, names: Sequence[str]
    ) -> NDArray:
        """Analytic ``df/dtheta``. The balances are linear in the vapour compositions
        ``y_i``, so ``df/dalpha`` is the vapour part of ``df/dx`` with ``dy/dx`` replaced by
        ``dy/dalpha = x (1 - x) / (1 + (alpha - 1) x)^2``; a holdup ``M`` divides its
        balances (``d f_i / d M = -f_i / M``)."""
        out = np.zeros((NS, len(names)))
        for j, name in enumerate(names):
            if name == "alpha":
                _, _, vs, vr, _ = self._flows(u)
                a, mt = self.alpha, self.MT
                # Python floats: on 9 stages a loop beats numpy's per-call overhead
                dy = [
                    xi * (1.0 - xi) / (1.0 + (a - 1.0) * xi) ** 2 for xi in x.tolist()
                ]
                f = NF - 1
                out[0, j] = vr * dy[1] / self.MD
                for i in range(1, NS - 1):
                    vin = vr if i < f else vs  # vapour in from below: vs from the feed
                    vout = vs if i > f else vr
                    out[i, j] = (vin * dy[i + 1] - vout * dy[i]) / mt
                out[-1, j] = -vs * dy[-1] / self.MB
            elif name == "MD":
                out[0, j] = -f0[0] / self.MD
            elif name == "MT":
                out[1:-1, j] = -f0[1:-1] / self.MT
            elif name == "MB":
                out[-1, j] = -f0[-1] / self.MB
            else:
                return super().rhs_param_derivative(x, u, f0, names)
        return out

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        x = np.asarray(x, dtype=float)
        lr, ls, vs, vr, b = self._flows(u)
        a = self.alpha
        dy = a / (1.0 + (a - 1.0) * x) ** 2
        jx = np.zeros((NS, NS))
        ju = np.zeros((NS, 1))
        f = NF - 1
        jx[0, 0] = -vr / self.MD
        jx[0, 1] = vr * dy[1] / self.MD
        for i in range(1, NS - 1):
            if i < f:
                lin, lout, vin, vout = lr, lr, vr, vr
                ju[i, 0] = (x[i - 1] - x[i]) / self.MT
            elif i == f:
                lin, lout, vin, vout = lr, ls, vs, vr
                ju[i, 0] = (x[i - 1] - x[i]) / self.MT
            else:
                lin, lout, vin, vout = ls, ls, vs, vs
                ju[i, 0] = (x[i - 1] - x[i]) / self.MT
            jx[i, i - 1] = lin / self.MT
            jx[i, i] = (-lout - vout * dy[i]) / self.MT
            jx[i, i + 1] = vin * dy[i + 1] / self.MT
        jx[-1, -2] = ls / self.MB
        jx[-1, -1] = (-b - vs * dy[-1]) / self.MB
        ju[-1, 0] = (x[-2] - x[-1]) / self.MB
        return jx, ju

    def boilup_derivative(self, x: ArrayLike) -> NDArray:
        """``df/dV`` (NS,): ``V`` enters ``V_R``, ``V_S`` and ``B = L_S - V_S`` with slope
        1, 1 and -1, so each balance gains its vapour difference (the reboiler also
        ``+x_NS`` from ``B``)."""
        x = np.asarray(x, dtype=float)
        a = self.alpha
        y = a * x / (1.0 + (a - 1.0) * x)
        out = np.empty(NS)
        out[0] = (y[1] - x[0]) / self.MD
        out[1:-1] = (y[2:] - y[1:-1]) / self.MT
        out[-1] = (x[-1] - y[-1]) / self.MB
        return out


@dataclass(frozen=True, kw_only=True)
class DistillationColumn(BequetteColumn):
    """Binary column: reflux ``L`` is the input, distillate composition ``xD = x1`` the output.

    Notes
    -----
    The equations are :class:`BequetteColumn`'s with the boil-up ``V`` a parameter.
    ``V = 3.204`` and ``NF = 5`` are derived so that ``xD = 0.7775``, ``xB = 0.2225`` at
    ``L = 2.704`` (plants.md §5).
    """

    name: ClassVar[str] = "distillation"
    input_names: ClassVar[tuple[str, ...]] = ("L",)
    input_units: ClassVar[tuple[str, ...]] = ("kmol/min",)
    output_states: ClassVar[tuple[int, ...]] = (0,)

    V: float = param(
        3.204,
        unit="kmol/min",
        provenance="derived",
        bounds=(0, math.inf),
        doc="boil-up (so D = B = 0.5)",
    )
    u_init: tuple[float, ...] = (2.704,)
    u_nom: tuple[float, ...] = (2.704,)
    prbs_range: tuple[float, float] = (2.435, 2.972)
    prbs_period: float = 2.5

    def input_bounds(self) -> tuple[float, float]:
        """``D = V_R - L >= 0`` and ``B = L + qF F - V >= 0``."""
        return (self.V - self.qF * self.F, self.V + (1.0 - self.qF) * self.F)

    def reflux_boilup(self, u: NDArray) -> tuple[float, float]:
        return float(u[0]), self.V
