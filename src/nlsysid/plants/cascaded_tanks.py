"""Cascaded Tanks benchmark plant: the grey-box structure of Schoukens et al. (2016).

Two tanks in cascade: a pump fills the upper tank, which drains through a small orifice
into the lower tank, which drains into a reservoir. The lower-tank level is measured
(y, in volts of an uncalibrated sensor); the upper tank is not. The benchmark's technical
note gives the structure (its Eqs. 1-2), not values::

    x1' = -k1 sqrt(x1) + k4 u
    x2' =  k2 sqrt(x1) - k3 sqrt(x2)
    y   =  x2

plus two hard nonlinearities: the upper tank overflows when it is full (part of the
overflow reaches the lower tank, the rest is lost), and the level sensor clips at 10 V.
This module adds what measured data needs: the lower tank overflows too (just above the
sensor's 10 V), the level sensor has an unknown zero offset ``h0`` (the outflow head is
``x2 + h0``; "sensors uncalibrated"), and the pump has an offset ``u0`` (flow ``k4 (u -
u0)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nlsysid.plants.base import KeyTerm, Plant, param
from nlsysid.plants.tanks_rk4 import CORRECTION_TERMS, PARAM_ORDER, rk4_kernel

#: below this level [V] the square root is continued linearly (finite slope at 0)
DELTA = 1e-3


def sroot(h: NDArray | float) -> NDArray:
    """``sqrt(h)`` for ``h >= DELTA``, continued by the chord ``h / sqrt(DELTA)`` below
    (continuous at ``DELTA``, 0 at 0, finite slope; negative for ``h < 0``).

    A level never goes negative physically, but an estimated initial state or a model
    under identification may try; the continuation keeps the right-hand side and its
    Jacobian finite there (the flow changes by at most sqrt(DELTA) ≈ 0.03 V^0.5).
    """
    h = np.asarray(h, dtype=float)
    return np.where(h < DELTA, h / math.sqrt(DELTA), np.sqrt(np.maximum(h, DELTA)))


def droot(h: float) -> float:
    """Derivative of :func:`sroot`."""
    return 1.0 / math.sqrt(DELTA) if h < DELTA else 0.5 / math.sqrt(h)


def spow(h: NDArray | float, a: NDArray | float) -> NDArray:
    """``h**a`` for ``h >= DELTA``, continued by the chord ``h DELTA**(a - 1)`` below:
    the outlet law ``q = k h^a`` with :func:`sroot`'s continuation (``a = 0.5`` is
    :func:`sroot` exactly)."""
    a_arr = np.asarray(a, dtype=float)
    if a_arr.ndim == 0 and float(a_arr) == 0.5:
        return sroot(h)
    h = np.asarray(h, dtype=float)
    return np.where(
        h < DELTA, h * DELTA ** (a_arr - 1.0), np.maximum(h, DELTA) ** a_arr
    )


def dpow(h: float, a: float) -> float:
    """Derivative of :func:`spow` in ``h``."""
    if a == 0.5:
        return droot(h)
    return DELTA ** (a - 1.0) if h < DELTA else a * h ** (a - 1.0)


def softplus(z: NDArray | float) -> NDArray:
    """``log(1 + e^z)``, overflow-safe."""
    z = np.asarray(z, dtype=float)
    return np.logaddexp(0.0, z)


def sigmoid(z: float) -> float:
    """Derivative of :func:`softplus` (overflow-safe)."""
    if z >= 0:
        return 1.0 / (1.0 + math.exp(-z))
    e = math.exp(z)
    return e / (1.0 + e)


def _level(flow: float, a: float) -> float:
    """The level ``h`` with ``h^a = flow`` (``flow >= DELTA^a``; squared for ``a =
    0.5``, as the closed form of Torricelli's law)."""
    return flow**2 if a == 0.5 else flow ** (1.0 / a)


def sqrt_x1(x: NDArray, u: NDArray, plant: CascadedTanks) -> NDArray:
    """Key term ``sqrt(x1)``: the outflow of the upper tank (Torricelli)."""
    return sroot(x[:, 0])


def sqrt_x2(x: NDArray, u: NDArray, plant: CascadedTanks) -> NDArray:
    """Key term ``sqrt(x2 + h0)``: the outflow of the lower tank (Torricelli; ``h0`` the
    sensor offset)."""
    return sroot(x[:, 1] + plant.h0)


def spill_x1(x: NDArray, u: NDArray, plant: CascadedTanks) -> NDArray:
    """Key term ``q1(x1)``: the upper tank's overflow (0 without ``overflow``)."""
    return plant.spill(x[:, 0], plant.x1_max)


def spill_x2(x: NDArray, u: NDArray, plant: CascadedTanks) -> NDArray:
    """Key term ``q2(x2)``: the lower tank's overflow (0 without ``overflow``)."""
    return plant.spill(x[:, 1], plant.x2_max)


@dataclass(frozen=True, kw_only=True)
class CascadedTanks(Plant):
    """Two cascaded tanks with square-root outflows, overflows, offsets and sensor clip.

    Parameters
    ----------
    k1, k2, k3 : float
        Outflow coefficients [V^0.5/s]: upper tank (its own level, ``k1``), upper into
        lower (the lower tank's level, ``k2``) and lower tank (``k3``).
    k4 : float
        Pump gain [1/s] (level rise in V/s per V of pump voltage).
    k5 : float
        Share of the upper tank's overflow that reaches the lower tank, in the lower
        tank's level units [-] (0: all lost).
    x1_max, x2_max : float
        Levels [V] at which the upper and the lower tank overflow.
    h0 : float
        Zero offset of the lower-tank sensor [V]: the outflow head is ``x2 + h0``.
    u0 : float
        Pump offset [V]: the pump delivers ``k4 (u - u0)``.
    y_max : float
        Sensor clip [V] (10 V, technical note).
    overflow_rate, overflow_width : float
        The weirs: a level ``x`` above its ``x_max`` spills ``overflow_rate * w *
        softplus((x - x_max)/w)`` (``w = overflow_width``), a smooth, stiff stand-in for
        a hard clip (fixed, not estimated).
    a1, a3 : float
        Outlet-law exponents of the upper and the lower tank: the outflows are ``k1
        x1^a1`` (into the lower tank ``k2 x1^a1``) and ``k3 (x2 + h0)^a3``; 0.5 is
        Torricelli's law (the technical note's Eqs. 1-2, the default). An orifice whose
        flow is partly laminar, a short pipe or an uncalibrated (nonlinear) level scale
        give another exponent, so the Cascaded Tanks study estimates them.
    overflow : bool
        Model both overflows (False: the plain Eqs. 1-2 of the technical note, with the
        offsets).

    Notes
    -----
    With the spills ``q1 = s(x1 - x1_max)``, ``q2 = s(x2 - x2_max)`` (0 when
    ``overflow`` is False)::

        x1' = -k1 sqrt(x1) + k4 (u - u0) - q1
        x2' =  k2 sqrt(x1) - k3 sqrt(x2 + h0) + k5 q1 - q2
        y   =  min(x2, y_max)

    (with ``a1, a3 != 0.5`` the square roots become ``x1^a1`` and ``(x2 + h0)^a3``).
    States are levels in the sensor's volts (uncalibrated; only the lower one is
    measured). The upper level is never measured, so its scale is not identifiable (``x1
    -> a x1`` with ``k1 -> sqrt(a) k1``, ``k2 -> k2 / sqrt(a)``, ``k4 -> a k4``, ``x1_max
    -> a x1_max`` gives the same output): ``k2`` is held at its value (the normalisation)
    and is not among ``greybox_params``.

    The technical note gives the structure and the 10 V clip but **no parameter values**:
    every value here is a *chosen* round initial guess (levels of a few volts, time
    constants of a few hundred seconds) for NL2SQ to estimate. ``h0``, ``u0``, ``x2_max``
    and the weirs are additions of this module (``replication/deviations.yaml``).

    How kSINDYc gets states: the upper level is not measured, so the Cascaded Tanks study
    (:mod:`nlsysid.studies.cascaded_tanks`) gives kSINDYc an *estimated* state: the free run of the
    NL2SQ-fitted grey-box model (from its estimated initial state) supplies ``x1``, the
    measured level supplies ``x2``, and kSINDYc regresses on them with the key terms
    ``sqrt(x1)``, ``sqrt(x2 + h0)`` and the spills (evaluated with the fitted plant's
    ``h0`` and overflow levels).

    References
    ----------
    M. Schoukens, P. Mattsson, T. Wigren, J.-P. Noël, "Cascaded tanks benchmark
    combining soft and hard nonlinearities", Workshop on Nonlinear System Identification
    Benchmarks, Brussels (2016), Eqs. 1-2; data doi 10.4121/12960104.
    """

    name: ClassVar[str] = "cascaded_tanks"
    state_names: ClassVar[tuple[str, ...]] = ("x1", "x2")
    state_units: ClassVar[tuple[str, ...]] = ("V", "V")
    input_names: ClassVar[tuple[str, ...]] = ("u",)
    input_units: ClassVar[tuple[str, ...]] = ("V",)
    output_states: ClassVar[tuple[int, ...]] = (1,)
    time_unit: ClassVar[str] = "s"
    citation: ClassVar[str] = (
        "Schoukens, Mattsson, Wigren, Noël (2016), Cascaded tanks benchmark, Eqs. 1-2"
    )
    key_terms: ClassVar[tuple[KeyTerm, ...]] = (
        KeyTerm("sqrt(x1)", sqrt_x1, "upper-tank outflow"),
        KeyTerm("sqrt(x2+h0)", sqrt_x2, "lower-tank outflow"),
        KeyTerm("q1(x1)", spill_x1, "upper-tank overflow"),
        KeyTerm("q2(x2)", spill_x2, "lower-tank overflow"),
    )
    library_terms: ClassVar[tuple[str, ...]] = ("1", "u", "k")
    greybox_params: ClassVar[tuple[str, ...]] = (
        "k1",
        "k3",
        "k4",
        "k5",
        "x1_max",
        "x2_max",
        "h0",
        "u0",
    )
    state_scale: ClassVar[tuple[float, ...]] = (5.0, 5.0)

    k1: float = param(
        0.05,
        unit="V^0.5/s",
        provenance="chosen",
        bounds=(0, math.inf),
        doc="upper-tank outflow coefficient (initial guess)",
    )
    k2: float = param(
        0.05,
        unit="V^0.5/s",
        provenance="chosen",
        bounds=(0, math.inf),
        doc="upper-to-lower inflow coefficient (normalisation of x1; held)",
    )
    k3: float = param(
        0.05,
        unit="V^0.5/s",
        provenance="chosen",
        bounds=(0, math.inf),
        doc="lower-tank outflow coefficient (initial guess)",
    )
    k4: float = param(
        0.035,
        unit="1/s",
        provenance="chosen",
        bounds=(0, math.inf),
        doc="pump gain (initial guess)",
    )
    k5: float = param(
        0.5,
        unit="-",
        provenance="chosen",
        bounds=(0, math.inf),
        doc="share of the upper overflow reaching the lower tank (initial guess)",
    )
    x1_max: float = param(
        10.0,
        unit="V",
        provenance="chosen",
        bounds=(0, math.inf),
        doc="upper-tank overflow level (initial guess)",
    )
    x2_max: float = param(
        10.5,
        unit="V",
        provenance="chosen",
        bounds=(0, math.inf),
        doc="lower-tank overflow level (initial guess, just above the sensor clip)",
    )
    h0: float = param(
        0.0,
        unit="V",
        provenance="chosen",
        doc="lower-tank sensor zero offset (initial guess)",
    )
    u0: float = param(
        0.0, unit="V", provenance="chosen", doc="pump offset (initial guess)"
    )
    y_max: float = param(
        10.0,
        unit="V",
        provenance="sourced",
        bounds=(0, math.inf),
        doc="sensor clip (technical note: 10 V)",
    )
    overflow_rate: float = param(
        1.0,
        unit="1/s",
        provenance="chosen",
        bounds=(0, math.inf),
        doc="weir drain rate above an overflow level (smooth clip; held)",
    )
    overflow_width: float = param(
        0.02,
        unit="V",
        provenance="chosen",
        bounds=(0, math.inf),
        doc="weir smoothing width (held)",
    )
    a1: float = param(
        0.5,
        unit="-",
        provenance="sourced",
        bounds=(0, 2),
        doc="upper outlet-law exponent (Torricelli: 0.5)",
    )
    a3: float = param(
        0.5,
        unit="-",
        provenance="sourced",
        bounds=(0, 2),
        doc="lower outlet-law exponent (Torricelli: 0.5)",
    )
    overflow: bool = True

    x0: tuple[float, ...] = (5.0, 5.0)
    u_init: tuple[float, ...] = (2.8,)
    u_nom: tuple[float, ...] = (3.3,)
    prbs_range: tuple[float, float] = (1.8, 3.8)
    u_bounds: tuple[float, float] = (0.0, 10.0)
    dt: float = 4.0
    horizon: float = 4092.0
    prbs_period: float = 200.0

    # ------------------------------------------------------------------ model

    def spill(self, h: NDArray | float, level: float) -> NDArray:
        """Overflow rate ``overflow_rate w softplus((h - level)/w)`` [V/s] (0 without
        ``overflow``)."""
        h = np.asarray(h, dtype=float)
        if not self.overflow:
            return np.zeros_like(h)
        w = self.overflow_width
        return self.overflow_rate * w * softplus((h - level) / w)

    def _dspill(self, h: float, level: float) -> float:
        if not self.overflow:
            return 0.0
        return self.overflow_rate * sigmoid((h - level) / self.overflow_width)

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        r1 = float(spow(x[0], self.a1))
        r2 = float(spow(x[1] + self.h0, self.a3))
        q1 = float(self.spill(x[0], self.x1_max))
        q2 = float(self.spill(x[1], self.x2_max))
        return np.array(
            [
                -self.k1 * r1 + self.k4 * (u[0] - self.u0) - q1,
                self.k2 * r1 - self.k3 * r2 + self.k5 * q1 - q2,
            ]
        )

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        x1, x2 = float(np.asarray(x)[0]), float(np.asarray(x)[1])
        g1, g2 = dpow(x1, self.a1), dpow(x2 + self.h0, self.a3)
        d1, d2 = self._dspill(x1, self.x1_max), self._dspill(x2, self.x2_max)
        jx = np.array(
            [
                [-self.k1 * g1 - d1, 0.0],
                [self.k2 * g1 + self.k5 * d1, -self.k3 * g2 - d2],
            ]
        )
        ju = np.array([[self.k4], [0.0]])
        return jx, ju

    def output(self, x: ArrayLike) -> NDArray:
        """``y = min(x2, y_max)``: the level sensor clips at ``y_max`` (10 V)."""
        return np.minimum(np.asarray(x, dtype=float)[..., [1]], self.y_max)

    def steady_state(
        self, u: ArrayLike, x_guess: ArrayLike | None = None, *, tol: float = 1e-12
    ) -> NDArray:
        """Steady state under a constant ``u``: Newton's method from the closed form
        without overflow (``x1^a1 = k4 (u - u0) / k1``, ``(x2 + h0)^a3 = k2 x1^a1 /
        k3``; square roots by default), which is exact when ``overflow`` is False."""
        u0 = float(np.atleast_1d(np.asarray(u, dtype=float))[0])
        r1 = max(self.k4 * (u0 - self.u0) / self.k1, float(spow(DELTA, self.a1)))
        x1 = _level(r1, self.a1)
        if self.overflow:
            x1 = min(x1, self.x1_max)
        x2 = _level(self.k2 * float(spow(x1, self.a1)) / self.k3, self.a3) - self.h0
        if self.overflow:
            x2 = min(x2, self.x2_max)
        guess = np.array([x1, x2])
        if not self.overflow and x1 >= DELTA and x2 + self.h0 >= DELTA:
            return guess
        # the weirs' smooth tails are not exactly 0 below the levels: refine
        return super().steady_state(u, guess if x_guess is None else x_guess, tol=tol)

    def simulate_rk4(
        self,
        u: ArrayLike,
        x0: ArrayLike,
        dt: float,
        *,
        params: dict[str, ArrayLike] | None = None,
        n_sub: int = 4,
        correction: ArrayLike | None = None,
    ) -> NDArray:
        """Fixed-step RK4 free run on the sample grid, for many parameter sets at once.

        The batched counterpart of :func:`nlsysid.simulate.simulate` for fits that need
        a whole finite-difference Jacobian per residual: every column is one parameter
        set (the right-hand side of :func:`batch_rhs`, compiled:
        :func:`~nlsysid.plants.tanks_rk4.rk4_kernel`).

        Parameters
        ----------
        u : array_like (N,) or (N, 1)
            Input, zero-order held over each interval.
        x0 : array_like (2,) or (P, 2)
            Initial states.
        dt : float
            Sample time.
        params : dict of name -> array_like (P,), optional
            Per-column parameter values (the others are this plant's).
        n_sub : int
            RK4 steps per sample interval (4: 1 s at Ts = 4 s, inside the stability limit
            of the 1/s weirs).
        correction : array_like (7,) or (P, 7), optional
            Coefficients of an additive correction of ``x2'`` on the library
            :data:`~nlsysid.plants.tanks_rk4.CORRECTION_TERMS` (the hybrid grey box;
            default none).

        Returns
        -------
        ndarray (N, P, 2)
            States on the sample grid (before the sensor's clip).
        """
        u = np.asarray(u, dtype=float).reshape(-1)
        x0 = np.atleast_2d(np.asarray(x0, dtype=float))
        cols = [np.asarray(v, dtype=float).reshape(-1) for v in (params or {}).values()]
        corr = None if correction is None else np.atleast_2d(correction)
        n_cols = max([x0.shape[0], 1 if corr is None else corr.shape[0]])
        n_cols = max([n_cols, *(c.size for c in cols)])
        p = {**self.params, **dict(zip(params or {}, cols, strict=True))}
        par = np.column_stack(
            [np.broadcast_to(np.asarray(p[k], float), (n_cols,)) for k in PARAM_ORDER]
        )
        c = np.zeros((n_cols, len(CORRECTION_TERMS)))
        if corr is not None:
            c[:] = corr
        with np.errstate(all="ignore"):
            return rk4_kernel(
                u,
                np.ascontiguousarray(np.broadcast_to(x0, (n_cols, 2)), dtype=float),
                np.ascontiguousarray(par),
                c,
                float(dt),
                int(n_sub),
                bool(self.overflow),
            )


def batch_rhs(
    p: dict[str, NDArray | float],
    x1: NDArray,
    x2: NDArray,
    u: NDArray | float,
    *,
    overflow: bool = True,
) -> tuple[NDArray, NDArray]:
    """:meth:`CascadedTanks.rhs` for many parameter sets at once (vectorised).

    ``p`` maps every parameter name to a scalar or an array broadcasting with ``x1``;
    the right-hand side of :meth:`CascadedTanks.simulate_rk4` (one pass for all the
    columns of a finite-difference Jacobian). Agrees with ``rhs`` to rounding (tested).
    """
    r1 = spow(x1, p.get("a1", 0.5))
    r2 = spow(x2 + p["h0"], p.get("a3", 0.5))
    if overflow:
        w, rate = p["overflow_width"], p["overflow_rate"]
        q1 = rate * w * softplus((x1 - p["x1_max"]) / w)
        q2 = rate * w * softplus((x2 - p["x2_max"]) / w)
    else:
        q1 = q2 = 0.0
    dx1 = -p["k1"] * r1 + p["k4"] * (u - p["u0"]) - q1
    dx2 = p["k2"] * r1 - p["k3"] * r2 + p["k5"] * q1 - q2
    return dx1, dx2
