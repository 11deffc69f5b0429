"""Exothermic CSTR with a cooling jacket (paper Eqs. 36-38; Morningred et al. 1992)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nlsysid.plants.base import KeyTerm, Plant, param


def arrhenius(x: NDArray, u: NDArray, plant: CSTR) -> NDArray:
    """Key term ``exp(-E/(R T))`` (Table 3 prints ``e^(u/RT)``: decoded, plants.md §0)."""
    return np.exp(-plant.E_over_R / x[:, 1])


@dataclass(frozen=True, kw_only=True)
class CSTR(Plant):
    """Exothermic CSTR, ``A -> P``, coolant flow ``qc`` as input, temperature ``T`` as output.

    Notes
    -----
    Paper Eqs. 36-38 (as printed; time in min)::

        dCa/dt = q/V (Caf - Ca) - k0 Ca exp(-E/(R T))
        dT/dt  = q/V (Tf - T) + (-dH) k0 Ca exp(-E/(R T)) / (rho Cp)
                 + rho_c Cp_c / (rho Cp V) qc [1 - exp(-hA / (qc rho_c Cp_c))] (Tcf - T)

    ``E/R = 9980 K`` is *derived*: with it the steady state at ``qc = 100`` is the paper's
    initial state (0.08235, 441.81) and at ``qc = 102`` ``T = 440.31 K`` (plants.md §2);
    the original Morningred value is 1.0e4. The run starts at the ``qc = 100`` steady state
    and steps to ``u_nom = 102`` l/min. Hopf point near ``qc = 114.1`` l/min.

    References
    ----------
    Morningred, Paden, Seborg, Mellichamp, Chem. Eng. Sci. 47 (1992) 755; Henson & Seborg,
    *Nonlinear Process Control*, Prentice Hall (1997).
    """

    name: ClassVar[str] = "cstr"
    state_names: ClassVar[tuple[str, ...]] = ("Ca", "T")
    state_units: ClassVar[tuple[str, ...]] = ("mol/l", "K")
    input_names: ClassVar[tuple[str, ...]] = ("qc",)
    input_units: ClassVar[tuple[str, ...]] = ("l/min",)
    output_states: ClassVar[tuple[int, ...]] = (1,)
    time_unit: ClassVar[str] = "min"
    citation: ClassVar[str] = "Morningred et al., Chem. Eng. Sci. 47 (1992) 755"
    key_terms: ClassVar[tuple[KeyTerm, ...]] = (
        KeyTerm("exp(-E/RT)", arrhenius, "Arrhenius factor"),
    )
    #: Table 3: [k_nl, u, Ca, T, Ca^2, T^2, Ca T, Ca u, T u]; the key term also enters as
    #: Ca*k_nl (the reaction rate), the product the true right-hand side contains
    library_terms: ClassVar[tuple[str, ...]] = ("1", "x", "u", "xx", "xu", "k", "xk")
    greybox_params: ClassVar[tuple[str, ...]] = ("hA", "k0", "E_over_R")
    analytic_params: ClassVar[tuple[str, ...]] = ("hA", "k0", "E_over_R", "minus_dH")
    state_scale: ClassVar[tuple[float, ...]] = (0.1, 440.0)

    q: float = param(
        100.0,
        unit="l/min",
        provenance="recalled",
        bounds=(0, math.inf),
        doc="feed flow",
    )
    V: float = param(
        100.0,
        unit="l",
        provenance="recalled",
        bounds=(0, math.inf),
        doc="reactor volume",
    )
    Caf: float = param(
        1.0,
        unit="mol/l",
        provenance="recalled",
        bounds=(0, math.inf),
        doc="feed concentration",
    )
    Tf: float = param(
        350.0,
        unit="K",
        provenance="recalled",
        bounds=(0, math.inf),
        doc="feed temperature",
    )
    Tcf: float = param(
        350.0,
        unit="K",
        provenance="recalled",
        bounds=(0, math.inf),
        doc="coolant inlet temperature (paper's Tc)",
    )
    k0: float = param(
        7.2e10,
        unit="1/min",
        provenance="recalled",
        bounds=(0, math.inf),
        doc="pre-exponential factor",
    )
    E_over_R: float = param(
        9980.0,
        unit="K",
        provenance="derived",
        bounds=(0, math.inf),
        doc="activation temperature E/R (original 1e4)",
    )
    minus_dH: float = param(
        2.0e5,
        unit="cal/mol",
        provenance="recalled",
        bounds=(0, math.inf),
        doc="heat of reaction -dH",
    )
    rho: float = param(
        1000.0, unit="g/l", provenance="recalled", bounds=(0, math.inf), doc="density"
    )
    Cp: float = param(
        1.0,
        unit="cal/(g K)",
        provenance="recalled",
        bounds=(0, math.inf),
        doc="heat capacity",
    )
    rho_c: float = param(
        1000.0,
        unit="g/l",
        provenance="recalled",
        bounds=(0, math.inf),
        doc="coolant density",
    )
    Cp_c: float = param(
        1.0,
        unit="cal/(g K)",
        provenance="recalled",
        bounds=(0, math.inf),
        doc="coolant heat capacity",
    )
    hA: float = param(
        7.0e5,
        unit="cal/(min K)",
        provenance="recalled",
        bounds=(0, math.inf),
        doc="heat-transfer coefficient x area",
    )

    x0: tuple[float, ...] = (0.08235, 441.81)
    u_init: tuple[float, ...] = (100.0,)
    u_nom: tuple[float, ...] = (102.0,)
    prbs_range: tuple[float, float] = (90.0, 110.0)
    u_bounds: tuple[float, float] = (1e-6, 1e4)
    dt: float = 0.01
    horizon: float = 10.0
    prbs_period: float = 0.25

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        ca, temp = x[0], x[1]
        qc = u[0]
        r = self.k0 * ca * math.exp(-self.E_over_R / temp)
        cool = (
            (self.rho_c * self.Cp_c / (self.rho * self.Cp * self.V))
            * qc
            * (1.0 - math.exp(-self.hA / (qc * self.rho_c * self.Cp_c)))
        )
        return np.array(
            [
                self.q / self.V * (self.Caf - ca) - r,
                self.q / self.V * (self.Tf - temp)
                + self.minus_dH * r / (self.rho * self.Cp)
                + cool * (self.Tcf - temp),
            ]
        )

    def rhs_param_derivative(
        self, x: NDArray, u: NDArray, f0: NDArray, names: Sequence[str]
    ) -> NDArray:
        """Analytic ``df/dtheta`` of the Arrhenius rate ``r = k0 Ca exp(-E/R / T)`` and of
        the coolant term ``c qc (1 - exp(-hA / (qc rho_c Cp_c)))``."""
        ca, temp = float(x[0]), float(x[1])
        qc = float(u[0])
        g = self.minus_dH / (self.rho * self.Cp)
        e = math.exp(-self.E_over_R / temp)  # shared by k0, E_over_R and minus_dH
        out = np.zeros((2, len(names)))
        for j, name in enumerate(names):
            if name == "k0":
                dr = ca * e
                out[0, j], out[1, j] = -dr, g * dr
            elif name == "E_over_R":
                dr = -self.k0 * ca * e / temp
                out[0, j], out[1, j] = -dr, g * dr
            elif name == "hA":
                c = self.rho_c * self.Cp_c / (self.rho * self.Cp * self.V)
                rc = self.rho_c * self.Cp_c
                out[1, j] = c * math.exp(-self.hA / (qc * rc)) / rc * (self.Tcf - temp)
            elif name == "minus_dH":
                out[1, j] = self.k0 * ca * e / (self.rho * self.Cp)
            else:
                return super().rhs_param_derivative(x, u, f0, names)
        return out

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        ca, temp = float(x[0]), float(x[1])
        qc = float(u[0])
        e = math.exp(-self.E_over_R / temp)
        k = self.k0 * e
        dk_dT = k * self.E_over_R / temp**2
        g = self.minus_dH / (self.rho * self.Cp)
        c = self.rho_c * self.Cp_c / (self.rho * self.Cp * self.V)
        a = self.hA / (self.rho_c * self.Cp_c)
        ex = math.exp(-a / qc)
        cool = c * qc * (1.0 - ex)
        dcool_dqc = c * (1.0 - ex) - c * qc * ex * (a / qc**2)
        jx = np.array(
            [
                [-self.q / self.V - k, -ca * dk_dT],
                [g * k, -self.q / self.V + g * ca * dk_dT - cool],
            ]
        )
        ju = np.array([[0.0], [dcool_dqc * (self.Tcf - temp)]])
        return jx, ju
