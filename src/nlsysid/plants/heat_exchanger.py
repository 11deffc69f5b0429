"""Counter-current fluid-fluid heat exchanger with an LMTD (paper Eqs. 39-42, corrected)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nlsysid.plants.base import KeyTerm, Plant, param

#: below this relative gap of the end differences the LMTD uses its series about a = b
LMTD_EPS = 1e-3


class TemperatureCrossError(ValueError):
    """The end temperature differences have opposite signs: the LMTD is undefined."""


def lmtd(a: float, b: float) -> tuple[float, float, float]:
    """``(L, dL/da, dL/db)`` of ``L = (a - b) / ln(a / b)`` for end differences ``a, b``.

    Near ``a = b`` (``|a/b - 1| < LMTD_EPS``) the indeterminate form 0/0 is replaced by its
    series ``L = b (1 + e/2 - e^2/12 + e^3/24)``, ``e = a/b - 1`` (truncation below 1e-13
    relative, so value and slopes are continuous at the switch to rounding level); its leading term is the limit
    ``(a + b) / 2`` of Zavala-Río et al., Rev. Mex. Ing. Quím. 4 (2005) 201.
    """
    if a * b <= 0:
        raise TemperatureCrossError(
            f"LMTD temperature cross: end differences {a:g} and {b:g} °F"
        )
    r = a / b
    if abs(r - 1.0) < LMTD_EPS:
        d = a - b
        e = d / b
        val = b * (1.0 + e / 2.0 - e * e / 12.0 + e**3 / 24.0)
        da = 0.5 - e / 6.0 + e * e / 8.0
        db = 0.5 + e / 6.0 - e * e / 24.0 - e**3 / 12.0
        return val, da, db
    ln = math.log(r)
    val = (a - b) / ln
    da = (ln - (a - b) / a) / ln**2
    db = (-ln + (a - b) / b) / ln**2
    return val, da, db


def inv_log_ratio(x: NDArray, u: NDArray, plant: HeatExchanger) -> NDArray:
    """Key term ``1 / log((Tpo - Tci)/(Tpi - Tco))``.

    Table 3 names ``log((Tpo-Tci)/(Tpi-Tco))``; in the balances it divides the end-difference
    gap (``UA dTlm = UA (a - b) / log(a/b)``), so the library holds its reciprocal and its
    products with the states (``Tco/log``, ``Tpo/log``), which span ``dTlm`` exactly.
    """
    a = x[:, 1] - plant.Tci
    b = plant.Tpi - x[:, 0]
    with np.errstate(all="ignore"):
        return 1.0 / np.log(a / b)


@dataclass(frozen=True, kw_only=True)
class HeatExchanger(Plant):
    """Process fluid (outlet ``Tpo``, measured) cooled by a coolant of flow ``Fc`` (input).

    Notes
    -----
    Lumped counter-current model, holdups at the mean of inlet and outlet (factor 2/M)::

        dTco/dt = 2/Mc [ Fc (Tci - Tco) + UA dTlm / Cpc ]
        dTpo/dt = 2/Mp [ Fp (Tpi - Tpo) - UA dTlm / Cpp ]
        dTlm    = [(Tpo - Tci) - (Tpi - Tco)] / ln[(Tpo - Tci) / (Tpi - Tco)]

    **Typo corrected**: Eq. 39 prints ``- UA dTlm / Cpp`` in the coolant balance, so both
    streams would lose heat. **All parameters are derived** (plants.md §3): (47.018, 44.58)
    °F is the steady state at ``Fc = 40``; the paper's (115, 150) °F is only an initial state
    (it cannot be a steady state of the same plant). A temperature cross raises
    :class:`TemperatureCrossError`.

    References
    ----------
    Paper ref. [46], likely Malleswararao & Chidambaram, J. Process Control (1992) (unread);
    plants.md §3.
    """

    name: ClassVar[str] = "heat_exchanger"
    state_names: ClassVar[tuple[str, ...]] = ("Tco", "Tpo")
    state_units: ClassVar[tuple[str, ...]] = ("°F", "°F")
    input_names: ClassVar[tuple[str, ...]] = ("Fc",)
    input_units: ClassVar[tuple[str, ...]] = ("lbm/min",)
    output_states: ClassVar[tuple[int, ...]] = (1,)
    time_unit: ClassVar[str] = "min"
    citation: ClassVar[str] = (
        "paper Eqs. 39-42 (coolant sign corrected); parameters derived"
    )
    key_terms: ClassVar[tuple[KeyTerm, ...]] = (
        KeyTerm("1/log((Tpo-Tci)/(Tpi-Tco))", inv_log_ratio),
    )
    #: Table 3: [k_nl, u, Tco, Tpo, Tco^2, Tpo^2, Tco Tpo, Tco u, Tpo u] plus x*k_nl
    library_terms: ClassVar[tuple[str, ...]] = ("1", "k", "u", "x", "xx", "xu", "xk")
    greybox_params: ClassVar[tuple[str, ...]] = ("UA",)
    analytic_params: ClassVar[tuple[str, ...]] = ("UA", "Mc", "Mp", "Cpc", "Cpp", "Fp")
    state_scale: ClassVar[tuple[float, ...]] = (50.0, 50.0)

    Tci: float = param(
        40.0, unit="°F", provenance="chosen", doc="coolant inlet temperature"
    )
    Tpi: float = param(
        150.0,
        unit="°F",
        provenance="chosen",
        doc="process inlet temperature (= initial Tpo)",
    )
    Cpc: float = param(
        1.0,
        unit="Btu/(lbm °F)",
        provenance="chosen",
        bounds=(0, math.inf),
        doc="coolant heat capacity",
    )
    Cpp: float = param(
        1.0,
        unit="Btu/(lbm °F)",
        provenance="chosen",
        bounds=(0, math.inf),
        doc="process heat capacity",
    )
    Fp: float = param(
        2.66287,
        unit="lbm/min",
        provenance="derived",
        bounds=(0, math.inf),
        doc="process flow (energy balance at the operating point)",
    )
    UA: float = param(
        8.88031,
        unit="Btu/(min °F)",
        provenance="derived",
        bounds=(0, math.inf),
        doc="overall conductance (Q / dTlm)",
    )
    Mc: float = param(
        100.0,
        unit="lbm",
        provenance="chosen",
        bounds=(0, math.inf),
        doc="coolant holdup",
    )
    Mp: float = param(
        100.0,
        unit="lbm",
        provenance="chosen",
        bounds=(0, math.inf),
        doc="process holdup",
    )

    x0: tuple[float, ...] = (115.0, 150.0)
    u_init: tuple[float, ...] = (40.0,)
    u_nom: tuple[float, ...] = (40.0,)
    prbs_range: tuple[float, float] = (36.0, 44.0)
    u_bounds: tuple[float, float] = (0.0, math.inf)
    dt: float = 0.1
    horizon: float = 60.0
    prbs_period: float = 1.5

    def check_state(self, x: NDArray) -> None:
        tco, tpo = float(x[0]), float(x[1])
        try:
            lmtd(tpo - self.Tci, self.Tpi - tco)
        except TemperatureCrossError as err:
            raise TemperatureCrossError(
                f"{self.name}: state (Tco, Tpo) = ({tco:g}, {tpo:g}) °F has a temperature "
                f"cross: Tpo - Tci = {tpo - self.Tci:g} and Tpi - Tco = {self.Tpi - tco:g} "
                "must have the same sign"
            ) from err

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        tco, tpo = x[0], x[1]
        q = self.UA * lmtd(tpo - self.Tci, self.Tpi - tco)[0]
        return np.array(
            [
                2.0 / self.Mc * (u[0] * (self.Tci - tco) + q / self.Cpc),
                2.0 / self.Mp * (self.Fp * (self.Tpi - tpo) - q / self.Cpp),
            ]
        )

    def rhs_param_derivative(
        self, x: NDArray, u: NDArray, f0: NDArray, names: Sequence[str]
    ) -> NDArray:
        """Analytic ``df/dtheta``; the duty ``q = UA L`` enters both balances, a capacity
        ``M`` divides its balance (``d f_i / d M = -f_i / M``)."""
        tco, tpo = float(x[0]), float(x[1])
        lm = lmtd(tpo - self.Tci, self.Tpi - tco)[0]  # the duty's LMTD (UA, Cpc, Cpp)
        out = np.zeros((2, len(names)))
        for j, name in enumerate(names):
            if name == "Mc":
                out[0, j] = -f0[0] / self.Mc
            elif name == "Mp":
                out[1, j] = -f0[1] / self.Mp
            elif name == "Fp":
                out[1, j] = 2.0 / self.Mp * (self.Tpi - tpo)
            elif name == "UA":
                out[0, j] = 2.0 / self.Mc * lm / self.Cpc
                out[1, j] = -2.0 / self.Mp * lm / self.Cpp
            elif name == "Cpc":
                out[0, j] = -2.0 / self.Mc * self.UA * lm / self.Cpc**2
            elif name == "Cpp":
                out[1, j] = 2.0 / self.Mp * self.UA * lm / self.Cpp**2
            else:
                return super().rhs_param_derivative(x, u, f0, names)
        return out

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        tco, tpo = float(x[0]), float(x[1])
        _, da, db = lmtd(tpo - self.Tci, self.Tpi - tco)
        # dL/dTco = -db, dL/dTpo = da
        gc, gp = 2.0 / self.Mc, 2.0 / self.Mp
        jx = np.array(
            [
                [gc * (-u[0] - self.UA * db / self.Cpc), gc * self.UA * da / self.Cpc],
                [
                    gp * self.UA * db / self.Cpp,
                    gp * (-self.Fp - self.UA * da / self.Cpp),
                ],
            ]
        )
        ju = np.array([[gc * (self.Tci - tco)], [0.0]])
        return jx, ju
