"""Three-tank hydraulic process (paper Eqs. 32-35)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nlsysid.plants.base import KeyTerm, Plant, param

#: below this level difference [m] the signed root is continued linearly (see ``sroot``)
DELTA = 1e-6


def sroot(d: NDArray | float) -> NDArray:
    """Signed root ``sgn(d) sqrt(|d|)``, continued linearly for ``|d| < DELTA``.

    The levels start at zero, where ``sqrt`` has an infinite slope; the linear piece keeps
    the Jacobian finite for the stiff solver and changes the flow by under 1e-3 m^0.5
    (a deviation from Eqs. 32-34, recorded in ``replication/deviations.yaml``).
    """
    d = np.asarray(d, dtype=float)
    a = np.abs(d)
    return np.where(
        a < DELTA, d / math.sqrt(DELTA), np.sign(d) * np.sqrt(np.maximum(a, DELTA))
    )


def sroot1(d: float) -> float:
    """Scalar :func:`sroot` (the right-hand side's hot path: no array overhead)."""
    a = abs(d)
    if a < DELTA:
        return d / math.sqrt(DELTA)
    return math.copysign(math.sqrt(a), d)


def droot(d: float) -> float:
    """Derivative of :func:`sroot`."""
    a = abs(d)
    return 1.0 / math.sqrt(DELTA) if a < DELTA else 0.5 / math.sqrt(a)


def sqrt_h1_h2(x: NDArray, u: NDArray, plant: ThreeTank) -> NDArray:
    """Key term ``sqrt(h1 - h2)`` (signed)."""
    return sroot(x[:, 0] - x[:, 1])


def sqrt_h2_h3(x: NDArray, u: NDArray, plant: ThreeTank) -> NDArray:
    """Key term ``sqrt(h2 - h3)`` (signed)."""
    return sroot(x[:, 1] - x[:, 2])


def sqrt_h3(x: NDArray, u: NDArray, plant: ThreeTank) -> NDArray:
    """Key term ``sqrt(h3)`` (signed)."""
    return sroot(x[:, 2])


def sqrt_h1_h2_point(x: NDArray, u: NDArray, plant: ThreeTank) -> float:
    """:func:`sqrt_h1_h2` at one point ``x (n_x,)`` (the same value, bit for bit)."""
    return sroot1(x[0] - x[1])


def sqrt_h2_h3_point(x: NDArray, u: NDArray, plant: ThreeTank) -> float:
    """:func:`sqrt_h2_h3` at one point."""
    return sroot1(x[1] - x[2])


def sqrt_h3_point(x: NDArray, u: NDArray, plant: ThreeTank) -> float:
    """:func:`sqrt_h3` at one point."""
    return sroot1(x[2])


@dataclass(frozen=True, kw_only=True)
class ThreeTank(Plant):
    """Three tanks in cascade fed by a pump; the level ``h3`` of the last tank is measured.

    Notes
    -----
    Paper Eqs. 32-35 (time in s)::

        dh1/dt = q1/A1 - c12 sqrt(h1 - h2)
        dh2/dt = c12 sqrt(h1 - h2) - c23 sqrt(h2 - h3)
        dh3/dt = c23 sqrt(h2 - h3) - c3 sqrt(h3)

    Signed roots (levels start at zero). All parameters are *derived* (plants.md §1): with
    ``A1 = 1.5e-3 m^2`` the steady state at ``u_nom = 0.5e-5 m^3/s`` is (0.914, 0.80, 0.692)
    m and the 2 % settling time about 5000 s, as the paper states; [43] could not be read.

    References
    ----------
    Paper ref. [43] (unread); plants.md §1.
    """

    name: ClassVar[str] = "three_tank"
    state_names: ClassVar[tuple[str, ...]] = ("h1", "h2", "h3")
    state_units: ClassVar[tuple[str, ...]] = ("m", "m", "m")
    input_names: ClassVar[tuple[str, ...]] = ("q1",)
    input_units: ClassVar[tuple[str, ...]] = ("m^3/s",)
    output_states: ClassVar[tuple[int, ...]] = (2,)
    time_unit: ClassVar[str] = "s"
    citation: ClassVar[str] = "paper Eqs. 32-35; parameters derived (plants.md §1)"
    key_terms: ClassVar[tuple[KeyTerm, ...]] = (
        KeyTerm("sqrt(h1-h2)", sqrt_h1_h2, point=sqrt_h1_h2_point),
        KeyTerm("sqrt(h2-h3)", sqrt_h2_h3, point=sqrt_h2_h3_point),
        KeyTerm("sqrt(h3)", sqrt_h3, point=sqrt_h3_point),
    )
    #: Table 3: [k_nl, u, h1, h2, h3, h1h2, h2h3, h3h1, h1u, h2u, h3u]
    library_terms: ClassVar[tuple[str, ...]] = ("k", "u", "x", "xx_cross", "xu")
    greybox_params: ClassVar[tuple[str, ...]] = ("c12", "c23", "c3")
    analytic_params: ClassVar[tuple[str, ...]] = ("A1", "c12", "c23", "c3")
    state_scale: ClassVar[tuple[float, ...]] = (1.0, 1.0, 1.0)

    A1: float = param(
        1.5e-3,
        unit="m^2",
        provenance="derived",
        bounds=(0, math.inf),
        doc="cross-section of tank 1 (sets the time scale)",
    )
    c12: float = param(
        9.8725e-3,
        unit="m^0.5/s",
        provenance="derived",
        bounds=(0, math.inf),
        doc="orifice coefficient tank 1 -> 2 (includes 1/A)",
    )
    c23: float = param(
        1.01430e-2,
        unit="m^0.5/s",
        provenance="derived",
        bounds=(0, math.inf),
        doc="orifice coefficient tank 2 -> 3",
    )
    c3: float = param(
        4.00706e-3,
        unit="m^0.5/s",
        provenance="derived",
        bounds=(0, math.inf),
        doc="outflow coefficient of tank 3",
    )

    x0: tuple[float, ...] = (0.0, 0.0, 0.0)
    u_init: tuple[float, ...] = (0.0,)
    u_nom: tuple[float, ...] = (0.5e-5,)
    prbs_range: tuple[float, float] = (0.0, 1.0e-5)
    u_bounds: tuple[float, float] = (0.0, math.inf)
    dt: float = 10.0
    horizon: float = 20000.0
    prbs_period: float = 500.0

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        h1, h2, h3 = float(x[0]), float(x[1]), float(x[2])
        f12 = self.c12 * sroot1(h1 - h2)
        f23 = self.c23 * sroot1(h2 - h3)
        f3 = self.c3 * sroot1(h3)
        return np.array([u[0] / self.A1 - f12, f12 - f23, f23 - f3])

    def rhs_param_derivative(
        self, x: NDArray, u: NDArray, f0: NDArray, names: Sequence[str]
    ) -> NDArray:
        """Analytic ``df/dtheta``: each outflow coefficient scales its signed root."""
        h1, h2, h3 = float(x[0]), float(x[1]), float(x[2])
        out = np.zeros((3, len(names)))
        for j, name in enumerate(names):
            if name == "c12":
                s = sroot1(h1 - h2)
                out[0, j], out[1, j] = -s, s
            elif name == "c23":
                s = sroot1(h2 - h3)
                out[1, j], out[2, j] = -s, s
            elif name == "c3":
                out[2, j] = -sroot1(h3)
            elif name == "A1":
                out[0, j] = -float(u[0]) / self.A1**2
            else:
                return super().rhs_param_derivative(x, u, f0, names)
        return out

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        g12 = self.c12 * droot(float(x[0]) - float(x[1]))
        g23 = self.c23 * droot(float(x[1]) - float(x[2]))
        g3 = self.c3 * droot(float(x[2]))
        jx = np.array(
            [
                [-g12, g12, 0.0],
                [g12, -g12 - g23, g23],
                [0.0, g23, -g23 - g3],
            ]
        )
        ju = np.array([[1.0 / self.A1], [0.0], [0.0]])
        return jx, ju
