"""Test-only plants for CANM: a linear plant with an affine term, an undamped pendulum, and
an unstable linear plant.

The first two register themselves (``test_linear2``, ``test_pendulum``), so registry-wide
tests hold them to the plant contract as they would a user's plant. ``UnstableLinear`` is
deliberately *not* registered (its ``name`` is set after the class is created): a plant
that grows without bound would be a trap for registry-wide identification tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nlsysid.plants import KeyTerm, Plant, param


def position(x: NDArray, u: NDArray, plant: Plant) -> NDArray:
    """Key term: the first state (module level, so it pickles)."""
    return x[:, 0]


def sine_angle(x: NDArray, u: NDArray, plant: Plant) -> NDArray:
    """Key term ``sin(theta)`` of the pendulum."""
    return np.sin(x[:, 0])


@dataclass(frozen=True, kw_only=True)
class LinearSecondOrder(Plant):
    """``x1' = x2``, ``x2' = -w^2 x1 - 2 z w x2 + w^2 k u + c``, ``y = x1``.

    Linear with a constant drift ``c``: its Jacobian linearisation is exact at every point
    (with the affine term), so Δ0 must vanish under every reading.
    """

    name: ClassVar[str] = "test_linear2"
    state_names: ClassVar[tuple[str, ...]] = ("x1", "x2")
    state_units: ClassVar[tuple[str, ...]] = ("-", "-/s")
    input_names: ClassVar[tuple[str, ...]] = ("u",)
    input_units: ClassVar[tuple[str, ...]] = ("-",)
    output_states: ClassVar[tuple[int, ...]] = (0,)
    time_unit: ClassVar[str] = "s"
    key_terms: ClassVar[tuple[KeyTerm, ...]] = (KeyTerm("x1", position),)
    greybox_params: ClassVar[tuple[str, ...]] = ("w", "z")
    state_scale: ClassVar[tuple[float, ...]] = (1.0, 1.0)

    w: float = param(
        1.5,
        unit="1/s",
        provenance="chosen",
        bounds=(0, math.inf),
        doc="natural frequency",
    )
    z: float = param(
        0.3, unit="-", provenance="chosen", bounds=(0, math.inf), doc="damping ratio"
    )
    k: float = param(2.0, unit="-", provenance="chosen", doc="static gain")
    c: float = param(
        0.4, unit="-/s^2", provenance="chosen", doc="constant drift (affine term)"
    )

    x0: tuple[float, ...] = (0.3, 0.0)
    u_init: tuple[float, ...] = (0.0,)
    u_nom: tuple[float, ...] = (1.0,)
    prbs_range: tuple[float, float] = (-1.0, 1.0)
    u_bounds: tuple[float, float] = (-10.0, 10.0)
    dt: float = 0.05
    horizon: float = 20.0
    prbs_period: float = 1.5

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        w2 = self.w * self.w
        return np.array(
            [
                x[1],
                -w2 * x[0] - 2 * self.z * self.w * x[1] + w2 * self.k * u[0] + self.c,
            ]
        )

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        w2 = self.w * self.w
        return (
            np.array([[0.0, 1.0], [-w2, -2 * self.z * self.w]]),
            np.array([[0.0], [w2 * self.k]]),
        )


@dataclass(frozen=True, kw_only=True)
class Pendulum(Plant):
    """Undamped pendulum ``theta'' = -w0^2 sin(theta) + u`` (torque per inertia), ``y = theta``.

    Marginally stable at every equilibrium ``sin(theta) = u / w0^2`` (eigenvalues
    ``±i w0 sqrt(cos theta)``): the t_cycle branch of CANM (Eq. 5).
    """

    name: ClassVar[str] = "test_pendulum"
    state_names: ClassVar[tuple[str, ...]] = ("theta", "omega")
    state_units: ClassVar[tuple[str, ...]] = ("rad", "rad/s")
    input_names: ClassVar[tuple[str, ...]] = ("u",)
    input_units: ClassVar[tuple[str, ...]] = ("rad/s^2",)
    output_states: ClassVar[tuple[int, ...]] = (0,)
    time_unit: ClassVar[str] = "s"
    key_terms: ClassVar[tuple[KeyTerm, ...]] = (KeyTerm("sin(theta)", sine_angle),)
    library_terms: ClassVar[tuple[str, ...]] = ("1", "x", "u", "k")
    greybox_params: ClassVar[tuple[str, ...]] = ("w0",)
    state_scale: ClassVar[tuple[float, ...]] = (0.2, 0.4)

    w0: float = param(
        2.0,
        unit="1/s",
        provenance="chosen",
        bounds=(0, math.inf),
        doc="small-angle frequency sqrt(g/l)",
    )

    x0: tuple[float, ...] = (0.2, 0.0)
    u_init: tuple[float, ...] = (0.0,)
    u_nom: tuple[float, ...] = (0.0,)
    prbs_range: tuple[float, float] = (-0.4, 0.4)
    u_bounds: tuple[float, float] = (-3.0, 3.0)
    dt: float = 0.01
    horizon: float = 20.0
    prbs_period: float = 2.0

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        return np.array([x[1], -(self.w0**2) * math.sin(x[0]) + u[0]])

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        return (
            np.array([[0.0, 1.0], [-(self.w0**2) * math.cos(float(x[0])), 0.0]]),
            np.array([[0.0], [1.0]]),
        )


@dataclass(frozen=True, kw_only=True)
class UnstableLinear(Plant):
    """``x' = a x + b u + c`` with ``a > 0``: unstable, and exactly linear (Δ0 = 0 in every
    region of Eqs. 6-7). Not registered (see the module docstring)."""

    state_names: ClassVar[tuple[str, ...]] = ("x",)
    state_units: ClassVar[tuple[str, ...]] = ("-",)
    input_names: ClassVar[tuple[str, ...]] = ("u",)
    input_units: ClassVar[tuple[str, ...]] = ("-",)
    output_states: ClassVar[tuple[int, ...]] = (0,)
    time_unit: ClassVar[str] = "s"
    state_scale: ClassVar[tuple[float, ...]] = (1.0,)

    a: float = param(
        0.15, unit="1/s", provenance="chosen", bounds=(0, math.inf), doc="growth rate"
    )
    b: float = param(1.0, unit="-/s", provenance="chosen", doc="input gain")
    c: float = param(0.05, unit="-/s", provenance="chosen", doc="constant drift")

    x0: tuple[float, ...] = (1.0,)
    u_init: tuple[float, ...] = (0.0,)
    u_nom: tuple[float, ...] = (0.5,)
    prbs_range: tuple[float, float] = (0.0, 1.0)
    u_bounds: tuple[float, float] = (-10.0, 10.0)
    dt: float = 0.05
    horizon: float = 10.0
    prbs_period: float = 1.0

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        return np.array([self.a * x[0] + self.b * u[0] + self.c])

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        return np.array([[self.a]]), np.array([[self.b]])


# set after class creation, so Plant.__init_subclass__ did not register it
UnstableLinear.name = "test_unstable_linear"  # type: ignore[misc]
