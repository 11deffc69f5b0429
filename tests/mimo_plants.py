"""A 2-input, 2-output test plant with a known answer (issue 24).

Polynomial right-hand side, so SINDYc's degree-2 library holds it exactly and NL2SQ can
estimate every coefficient::

    dx1/dt = -a1 x1 + b x1 x2 + c1 u1
    dx2/dt = -a2 x2 - e x2^2 + c2 u2 + d u1

``y = (x1, x2)``. The class is not registered (tests that walk the registry stay as they
are); use it directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nlsysid.plants import REGISTRY, Plant, param


@dataclass(frozen=True, kw_only=True)
class ToyMIMO(Plant):
    """Two coupled first-order states, two inputs, both states measured."""

    name: ClassVar[str] = "toy_mimo"
    state_names: ClassVar[tuple[str, ...]] = ("x1", "x2")
    state_units: ClassVar[tuple[str, ...]] = ("m", "m")
    input_names: ClassVar[tuple[str, ...]] = ("u1", "u2")
    input_units: ClassVar[tuple[str, ...]] = ("V", "V")
    output_states: ClassVar[tuple[int, ...]] = (0, 1)
    time_unit: ClassVar[str] = "s"
    citation: ClassVar[str] = "test plant (tests/mimo_plants.py)"
    library_terms: ClassVar[tuple[str, ...]] = ("1", "x", "u", "xx", "xu")
    greybox_params: ClassVar[tuple[str, ...]] = ("a1", "a2", "b", "c1", "c2", "d", "e")
    state_scale: ClassVar[tuple[float, ...]] = (1.0, 1.0)

    a1: float = param(1.0, unit="1/s", provenance="derived", bounds=(0, math.inf))
    a2: float = param(0.5, unit="1/s", provenance="derived", bounds=(0, math.inf))
    b: float = param(-0.3, unit="1/(m s)", provenance="derived", bounds=(-10, 10))
    c1: float = param(1.0, unit="m/(V s)", provenance="derived", bounds=(0, math.inf))
    c2: float = param(0.8, unit="m/(V s)", provenance="derived", bounds=(0, math.inf))
    d: float = param(0.3, unit="m/(V s)", provenance="derived", bounds=(-10, 10))
    e: float = param(0.2, unit="1/(m s)", provenance="derived", bounds=(0, math.inf))

    x0: tuple[float, ...] = (0.0, 0.0)
    u_init: tuple[float, ...] = (0.5, 0.5)
    u_nom: tuple[float, ...] = (0.7, 0.4)
    prbs_range: tuple[float, float] = (0.0, 1.0)
    u_bounds: tuple[float, float] = (-10.0, 10.0)
    dt: float = 0.1
    horizon: float = 60.0
    prbs_period: float = 2.0

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        x1, x2 = x[0], x[1]
        return np.array(
            [
                -self.a1 * x1 + self.b * x1 * x2 + self.c1 * u[0],
                -self.a2 * x2 - self.e * x2 * x2 + self.c2 * u[1] + self.d * u[0],
            ]
        )

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        x1, x2 = float(np.asarray(x)[0]), float(np.asarray(x)[1])
        jx = np.array(
            [
                [-self.a1 + self.b * x2, self.b * x1],
                [0.0, -self.a2 - 2.0 * self.e * x2],
            ]
        )
        ju = np.array([[self.c1, 0.0], [self.d, self.c2]])
        return jx, ju


# a test plant, not a registered one
REGISTRY.pop(ToyMIMO.name, None)
