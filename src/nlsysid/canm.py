"""CANM: the nonlinearity measure Δ0 and its classes (paper §2, Eqs. 2-8, Table 1).

Δ0 compares the true (nonlinear) response with the response of the Jacobian linearisation
at an operating point P under the same excitation (Eq. 2)::

    Δ0 = |∫ y_true dt - ∫ y_lin dt| / |∫ y_true dt|

over a window that depends on the stability of P (Table 1): the settling time t_f of the
nonlinear response when P is stable (Eq. 4), one oscillation period t_cycle when it is
marginally stable (Eq. 5), and, when it is unstable, the mean over regions R_1 ... R_n of
the record, the linearisation being re-taken at the start of each region at the current
true state (Eqs. 6-7). Several operating points are averaged (Eq. 3) and Δ0 is classed as
mild (≤ 0.3), medium (≤ 0.7) or high (Eq. 8).

Every reading the paper leaves open is a field of :class:`CANMOptions`
(``shared/reference/plants.md`` §6):

``point`` - the linearisation point P
    ``"final"``: the steady state reached under the nominal input ``u_nom`` (the step's
    final level); ``"initial"``: the steady state before the step, under ``u_init`` (the
    step's first level); ``"start"``: the initial state ``x0`` itself under the first input
    sample, with the affine term ``f(x0, u0)`` kept because ``x0`` need not be a steady
    state (the paper: "the initial condition by itself is an operating point"). For PRBS
    (no final level) ``"final"`` is the steady state under ``u_nom`` - the nominal point
    the PRBS is spread around, the operating point Table 6 lists - and ``"initial"`` the
    one under the plant's ``u_init``.
``lin_x0`` - the initial state of the linear response
    ``"plant"``: the true plant's initial state ``x0`` (the two models run the same
    experiment); ``"point"``: the linearisation point (the linear model starts at rest).
``normalisation``
    ``"minmax"``: both responses are mapped by the min-max of ``y_true`` over the window,
    ``(y - min y_true) / (max y_true - min y_true)`` (§4.2: "t, u and y_True ... are
    normalized between 0 and 1"; normalising time to [0, 1] scales both integrals by the
    same factor and cancels in the ratio); ``"none"``: physical units.
``band`` - the settling band defining t_f
    A fraction of the total output change ``|y_inf - y(0)|`` (of the largest excursion
    when the output starts at its final value); the paper names none; 0.02 and 0.05 are
    the two common ones.
``window`` - the integration window
    ``"settling"`` (Table 1 as printed): t_f for a stable point, t_cycle for a marginal
    one; a PRBS record never settles, so its window is the whole record. ``"horizon"``:
    the whole record for every case. For an unstable point the regions always cover the
    whole record (the paper's t_n "applied by the user" is the plant's horizon).

Default reading (one, chosen on physical grounds)
-------------------------------------------------
``point="final"``, ``lin_x0="plant"``, ``normalisation="minmax"``, ``band=0.02``,
``window="settling"``:

* P is the stable steady state the process is *operated* at, under its nominal input -
  the point a linear model or controller of the plant would be built around, and the
  point Case (i) refers to ("the settling time of the nonlinear system around the
  vicinity of the stable steady state operating point P"). The state before the step is
  no operating point for a start-up (the three-tank starts empty, where the square-root
  outflow has an infinite slope).
* Both models start from the same physical state: Δ0 should measure how differently the
  two models respond to one experiment, not an initial-condition mismatch.
* A nonlinearity measure must not change with the output's unit or offset (K vs °C, a
  level datum): min-max scaling by the true response makes Δ0 invariant under
  ``y -> a y + b``; with ``"none"`` the CSTR's Δ0 is dominated by its 440 K offset.
* 2 % is the standard settling band of process control; the window is Eq. 4's t_f.

Numerical choices (documented, not readings)
--------------------------------------------
* The stability case is decided from the eigenvalues of ``df/dx`` at P: unstable if
  ``max Re λ > eig_tol * ρ``, marginal if ``|max Re λ| ≤ eig_tol * ρ``, else stable, with
  ``ρ`` the spectral radius (``eig_tol = 1e-6``: a relative test, so it does not depend on
  the plant's time unit; ``ρ = 0`` is marginal).
* t_f and t_cycle fall between samples; the integrals are trapezoid sums on the grid with
  the last partial interval interpolated linearly, so Δ0 is continuous in t_f and does not
  depend materially on the sample time (tested at ``dt`` and ``dt/2``).
* t_cycle is measured from the true response: the time between its first two upward
  crossings of the mid-range level; without two crossings, ``2π / max|Im λ|`` of the
  linearisation, else the horizon.
* A steady state is found by Newton's method from ``x0`` when the plant is already at
  rest there (it would move by under 0.1 % of its scale over the horizon at its initial
  rate - this keeps an unstable equilibrium the run starts at), otherwise from the state
  the plant reaches from ``x0`` after five horizons (the branch it actually settles on).
* The true plant is integrated with ``rtol = 1e-10``: Δ0 is a difference of two nearly
  equal integrals, and a linear plant must give Δ0 = 0 to 1e-9. A true response whose
  range is below 1e-8 of its magnitude counts as constant: under min-max scaling Δ0 is
  then undefined (:class:`CANMError`), not solver noise blown up.
* Unstable case: the regions are ``n_regions`` equal pieces of the grid; each region's
  linear model is the affine Taylor expansion at the true state and input at its start,
  and its response starts at that true state (``lin_x0`` does not apply). The min-max
  scaling is that of the whole record.
* Several operating points (Eq. 3, ``operating_inputs``): for each input level ``u_j`` the
  plant starts at its steady state under ``u_j`` and the excitation is translated so that
  its reference level (the step's first level, the plant's ``u_init`` for PRBS) becomes
  ``u_j``; the PRBS realisation is the same at every point.

Nothing here is tuned toward the paper's printed values; the interpretation search
(:mod:`nlsysid.replication.search`) only *compares* every reading with them.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from nlsysid.linear import linear_response, linearize
from nlsysid.plants.base import Plant
from nlsysid.signals import Excitation, Step
from nlsysid.simulate import SimulationError, simulate, time_grid

#: allowed values of the string readings (the first is the default)
POINTS = ("final", "initial", "start")
LIN_X0 = ("plant", "point")
NORMALISATIONS = ("minmax", "none")
WINDOWS = ("settling", "horizon")
CASES = ("stable", "marginal", "unstable")
LEVELS = ("mild", "medium", "high")
#: Eq. 8 class limits
MILD_MAX = 0.3
MEDIUM_MAX = 0.7
#: a reading "reproduces" a printed Δ0 when within this relative distance of it
VALUE_RTOL = 0.10
#: the readings the search varies (the other options stay at the base's values)
READING_FIELDS = ("point", "lin_x0", "normalisation", "band", "window")

# x0 counts as "at rest" under u when it would move by under this fraction of its scale
# over one horizon at its initial rate (see the module docstring)
_REST_FRACTION = 1e-3
# y_true counts as constant when its range is below this fraction of its magnitude
_CONSTANT_RTOL = 1e-8


class CANMError(ValueError):
    """Δ0 is undefined for this response (e.g. nothing is excited)."""


# ---------------------------------------------------------------------------- options


def _check_choice(name: str, value: Any, allowed: Sequence[str]) -> None:
    if value not in allowed:
        raise ValueError(
            f"CANMOptions.{name} must be one of {list(allowed)}, got {value!r}"
        )


@dataclass(frozen=True)
class CANMOptions:
    """The reading of Eqs. 2-8 (see the module docstring for each choice).

    Parameters
    ----------
    point : {"final", "initial", "start"}
        Linearisation point P. Default ``"final"``.
    lin_x0 : {"plant", "point"}
        Initial state of the linear response. Default ``"plant"``.
    normalisation : {"minmax", "none"}
        Scaling of both responses by the true response's range. Default ``"minmax"``.
    band : float
        Settling band in (0, 0.5], a fraction of the output change. Default 0.02.
    window : {"settling", "horizon"}
        Integration window. Default ``"settling"`` (Table 1).
    n_regions : int
        Number of regions R_x for an unstable point (Eqs. 6-7). Default 10.
    operating_inputs : tuple of float or None
        Input levels of several operating points, averaged by Eq. 3; None (default): the
        single point given by the plant and the excitation.
    eig_tol : float
        Relative tolerance of the stability test on the eigenvalues. Default 1e-6.
    rtol : float
        Relative tolerance of the true plant's integration. Default 1e-10.
    """

    point: str = "final"
    lin_x0: str = "plant"
    normalisation: str = "minmax"
    band: float = 0.02
    window: str = "settling"
    n_regions: int = 10
    operating_inputs: tuple[float, ...] | None = None
    eig_tol: float = 1e-6
    rtol: float = 1e-10

    def __post_init__(self) -> None:
        _check_choice("point", self.point, POINTS)
        _check_choice("lin_x0", self.lin_x0, LIN_X0)
        _check_choice("normalisation", self.normalisation, NORMALISATIONS)
        _check_choice("window", self.window, WINDOWS)
        if isinstance(self.band, bool) or not isinstance(self.band, int | float):
            raise ValueError(f"CANMOptions.band must be a number, got {self.band!r}")
        if not 0.0 < float(self.band) <= 0.5:
            raise ValueError(
                f"CANMOptions.band must lie in (0, 0.5], got {self.band!r}"
            )
        if (
            isinstance(self.n_regions, bool)
            or not isinstance(self.n_regions, int)
            or self.n_regions < 1
        ):
            raise ValueError(
                f"CANMOptions.n_regions must be a positive integer, got {self.n_regions!r}"
            )
        if self.operating_inputs is not None:
            try:
                ops = tuple(float(v) for v in self.operating_inputs)
            except (TypeError, ValueError):
                raise ValueError(
                    "CANMOptions.operating_inputs must be a sequence of numbers, got "
                    f"{self.operating_inputs!r}"
                ) from None
            if not ops or not all(math.isfinite(v) for v in ops):
                raise ValueError(
                    "CANMOptions.operating_inputs must hold at least one finite number, "
                    f"got {self.operating_inputs!r}"
                )
            object.__setattr__(self, "operating_inputs", ops)
        for name in ("eig_tol", "rtol"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
                raise ValueError(
                    f"CANMOptions.{name} must be a positive number, got {v!r}"
                )

    def replace(self, **changes: Any) -> CANMOptions:
        """A copy with some options changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @property
    def label(self) -> str:
        """Compact name of the reading, e.g. ``final/plant/minmax/0.02/settling``."""
        return "/".join(str(getattr(self, f)) for f in READING_FIELDS)


# ---------------------------------------------------------------------------- result


@dataclass(frozen=True)
class CANMResult:
    """Δ0 of one plant under one excitation and one reading.

    Attributes
    ----------
    delta0 : float
        Δ0 (Eq. 4, 5 or 7; the Eq. 3 mean with several operating points).
    level : {"mild", "medium", "high"}
        Eq. 8 class.
    case : {"stable", "marginal", "unstable"} or "mixed"
        Stability of the linearisation point ("mixed" when operating points differ).
    t_f : float
        End of the integration window (t_f, t_cycle or t_n) in the plant's time unit.
    eigenvalues : ndarray
        Eigenvalues of ``df/dx`` at the linearisation point.
    t, u, y_true, y_lin : ndarray
        The grid, the input and the two responses (physical units; for an unstable point
        ``y_lin`` is the piecewise response of the region models).
    options : CANMOptions
        The reading.
    x_op, u_op : ndarray
        The linearisation point.
    settled : bool
        False when the true step response had not settled within the horizon (then
        ``t_f`` is the horizon).
    region_bounds : ndarray
        Times ``t_0 < t_1 < ... < t_n`` of the regions (unstable case; else empty).
    region_delta0 : ndarray
        Δ0 of each region (Eq. 6; unstable case; else empty).
    points : tuple of CANMResult
        Per-operating-point results (Eq. 3); empty for a single point. With several
        points ``t``, ``y_true``, ``y_lin``, ``t_f``, ``eigenvalues`` are the first
        point's.
    plant, excitation : str
        Names.
    """

    delta0: float
    level: str
    case: str
    t_f: float
    eigenvalues: NDArray
    t: NDArray
    u: NDArray
    y_true: NDArray
    y_lin: NDArray
    options: CANMOptions
    x_op: NDArray
    u_op: NDArray
    settled: bool = True
    region_bounds: NDArray = field(default_factory=lambda: np.empty(0))
    region_delta0: NDArray = field(default_factory=lambda: np.empty(0))
    points: tuple[CANMResult, ...] = ()
    plant: str = ""
    excitation: str = ""

    @property
    def n_regions(self) -> int:
        """Number of regions used (0 unless the case is unstable)."""
        return int(self.region_delta0.size)

    def to_frame(self) -> pd.DataFrame:
        """Tidy frame ``t, y_true, y_lin, in_window`` for plotting."""
        return pd.DataFrame(
            {
                "t": self.t,
                "u": self.u,
                "y_true": self.y_true,
                "y_lin": self.y_lin,
                "in_window": self.t <= self.t_f + 1e-12 * max(1.0, abs(self.t_f)),
            }
        )


# ---------------------------------------------------------------------------- pieces


def classify(delta0: float) -> str:
    """Eq. 8: ``"mild"`` (Δ0 ≤ 0.3), ``"medium"`` (0.3 < Δ0 ≤ 0.7), ``"high"`` (> 0.7).

    Raises
    ------
    ValueError
        If ``delta0`` is NaN or negative.
    """
    d = float(delta0)
    if math.isnan(d) or d < 0:
        raise ValueError(f"Δ0 must be a non-negative number, got {delta0!r}")
    if d <= MILD_MAX:
        return "mild"
    if d <= MEDIUM_MAX:
        return "medium"
    return "high"


def stability_case(eigenvalues: ArrayLike, eig_tol: float = 1e-6) -> str:
    """Table 1's case from the eigenvalues of the Jacobian at P.

    ``"unstable"`` if ``max Re λ > eig_tol ρ``, ``"marginal"`` if ``|max Re λ| ≤ eig_tol ρ``
    (``ρ`` the spectral radius; all-zero eigenvalues are marginal), else ``"stable"``.
    """
    ev = np.asarray(eigenvalues, dtype=complex)
    rho = float(np.max(np.abs(ev))) if ev.size else 0.0
    thr = eig_tol * rho
    re_max = float(np.max(ev.real)) if ev.size else 0.0
    if re_max > thr:
        return "unstable"
    if re_max >= -thr:
        return "marginal"
    return "stable"


def _interp_at(t: NDArray, y: NDArray, t_end: float) -> tuple[int, float]:
    """Index ``k`` of the last sample at or before ``t_end`` and ``y(t_end)`` (linear)."""
    k = int(np.searchsorted(t, t_end, side="right")) - 1
    k = min(max(k, 0), t.size - 1)
    if k == t.size - 1 or t_end <= t[k]:
        return k, float(y[k])
    s = (t_end - t[k]) / (t[k + 1] - t[k])
    return k, float(y[k] + s * (y[k + 1] - y[k]))


def integral_to(t: NDArray, y: NDArray, t_end: float) -> float:
    """Trapezoid integral of ``y`` over ``[t[0], t_end]``, the last partial interval with
    ``y`` interpolated linearly (continuous in ``t_end``)."""
    k, y_end = _interp_at(t, y, t_end)
    area = float(np.trapezoid(y[: k + 1], t[: k + 1])) if k > 0 else 0.0
    if t_end > t[k]:
        area += 0.5 * (y[k] + y_end) * (t_end - t[k])
    return area


def settling_time(
    t: NDArray, y: NDArray, y_inf: float, band: float
) -> tuple[float, bool]:
    """The time after which ``|y - y_inf| ≤ band · ref`` holds to the end of the record.

    ``ref = |y_inf - y(0)|`` (the total change), or the largest excursion ``max |y - y_inf|``
    when the output starts at its final value. The crossing is interpolated between
    samples. Returns ``(t_s, settled)``; ``settled`` is False (and ``t_s`` the last time)
    when the record ends outside the band.
    """
    e = np.asarray(y, dtype=float) - y_inf
    ref = abs(float(e[0]))
    if ref == 0.0:
        ref = float(np.max(np.abs(e)))
    if ref == 0.0:
        return float(t[0]), True
    b = band * ref
    out = np.flatnonzero(np.abs(e) > b)
    if out.size == 0:
        return float(t[0]), True
    k = int(out[-1])
    if k == t.size - 1:
        return float(t[-1]), False
    ek, ek1 = e[k], e[k + 1]
    target = b if ek > 0 else -b
    s = (target - ek) / (ek1 - ek)
    return float(t[k] + s * (t[k + 1] - t[k])), True


def cycle_time(t: NDArray, y: NDArray, eigenvalues: ArrayLike | None = None) -> float:
    """One period t_cycle of a sustained oscillation (Eq. 5).

    The time between the first two upward crossings of the mid-range level
    ``(max y + min y) / 2`` (interpolated); without two crossings ``2π / max|Im λ|`` of the
    given eigenvalues, else the record length.
    """
    y = np.asarray(y, dtype=float)
    s = y - 0.5 * (float(np.max(y)) + float(np.min(y)))
    k = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
    if k.size >= 2:
        tc = t[k] + (t[k + 1] - t[k]) * (-s[k]) / (s[k + 1] - s[k])
        return float(tc[1] - tc[0])
    span = float(t[-1] - t[0])
    if eigenvalues is not None:
        im = float(np.max(np.abs(np.imag(np.asarray(eigenvalues)))))
        if im > 0:
            return min(2.0 * math.pi / im, span)
    return span


def _ratio(
    t: NDArray,
    y_true: NDArray,
    y_lin: NDArray,
    t_end: float,
    scale: tuple[float, float] | None,
) -> float:
    """Eq. 2 on ``[t[0], t_end]`` with the responses mapped by ``scale = (lo, range)``."""
    if scale is not None:
        lo, rng = scale
        y_true = (y_true - lo) / rng
        y_lin = (y_lin - lo) / rng
    it = integral_to(t, y_true, t_end)
    il = integral_to(t, y_lin, t_end)
    if it == 0.0:
        raise CANMError(
            "the integral of y_true over the window is zero: Δ0 (Eq. 2) is undefined"
        )
    return abs(it - il) / abs(it)


def _minmax(t: NDArray, y: NDArray, t_end: float) -> tuple[float, float]:
    """``(min, max - min)`` of ``y`` over ``[t[0], t_end]`` (interpolated end included)."""
    k, y_end = _interp_at(t, y, t_end)
    seg = np.append(y[: k + 1], y_end)
    lo, hi = float(np.min(seg)), float(np.max(seg))
    # a range within the integration error (rtol 1e-10) is no response: min-max scaling
    # would turn solver noise into an arbitrary Δ0
    if not hi - lo > _CONSTANT_RTOL * max(abs(lo), abs(hi)):
        raise CANMError(
            f"y_true is constant over the window (range {hi - lo:.3g} at level "
            f"{max(abs(lo), abs(hi)):.6g}): nothing is excited and the min-max "
            "normalisation (and Δ0) is undefined"
        )
    return lo, hi - lo


# ---------------------------------------------------------------------------- one experiment


class _Run:
    """One true experiment (plant, grid, input, true response) shared by many readings.

    Caches steady states by input level and linear responses by ``(point, lin_x0)``, so
    the interpretation search simulates each cell once.
    """

    def __init__(
        self,
        plant: Plant,
        excitation: Excitation,
        t: NDArray,
        u: NDArray,
        x0: NDArray,
        u_before: float,
        u_after: float,
        rtol: float,
    ) -> None:
        if plant.n_inputs != 1 or plant.n_outputs != 1:
            raise ValueError(
                f"{plant.name}: CANM is defined for SISO plants (paper §2); this one has "
                f"{plant.n_inputs} inputs and {plant.n_outputs} outputs"
            )
        self.plant = plant
        self.excitation = excitation
        self.is_step = isinstance(excitation, Step)
        self.t = t
        self.u = u
        self.x0 = x0
        self.u_before = u_before
        self.u_after = u_after
        traj = simulate(plant, t, u, x0, rtol=rtol)
        self.x_true = traj.x
        self.y_true = traj.y[:, 0]
        self._ss: dict[float, NDArray] = {}
        self._lin: dict[tuple[str, str], tuple[NDArray, NDArray, NDArray, NDArray]] = {}

    def steady_state(self, u_level: float) -> NDArray:
        key = float(u_level)
        if key not in self._ss:
            self._ss[key] = _steady_from(self.plant, key, self.x0)
        return self._ss[key]

    def point(self, which: str) -> tuple[NDArray, NDArray]:
        if which == "final":
            return self.steady_state(self.u_after), np.array([self.u_after])
        if which == "initial":
            return self.steady_state(self.u_before), np.array([self.u_before])
        return self.x0.copy(), self.u[0].copy()

    def linear(
        self, which: str, lin_x0: str
    ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """``(y_lin, eigenvalues, x_op, u_op)`` of the linearisation at ``which``."""
        key = (which, lin_x0)
        if key not in self._lin:
            x_op, u_op = self.point(which)
            lin = linearize(self.plant, x_op, u_op, affine=True)
            start = self.x0 if lin_x0 == "plant" else x_op
            y_lin = linear_response(lin, self.t, self.u, start).y[:, 0]
            self._lin[key] = (y_lin, lin.eigenvalues, x_op, u_op)
        return self._lin[key]


def _steady_from(plant: Plant, u_level: float, x0: NDArray) -> NDArray:
    """Steady state under ``u_level`` near ``x0`` (see the module docstring)."""
    ua = np.array([u_level])
    with np.errstate(all="ignore"):
        rate = np.asarray(plant.rhs(0.0, x0, ua), dtype=float)
    if np.all(np.isfinite(rate)):
        moved = float(np.max(np.abs(rate) / plant.scale)) * plant.horizon
        if moved <= _REST_FRACTION:
            try:
                return _refine(plant, ua, x0)
            except RuntimeError:
                pass
    guess = x0
    try:
        t = np.array([0.0, 5.0 * plant.horizon])
        guess = simulate(plant, t, np.vstack([ua, ua]), x0, check_input=False).x[-1]
    except SimulationError:
        pass  # e.g. a run that leaves the model's domain: Newton from x0 instead
    return _refine(plant, ua, guess)


def _refine(plant: Plant, ua: NDArray, guess: NDArray) -> NDArray:
    """``plant.steady_state`` from ``guess``; if its solver gives up, plain Newton steps
    with the analytic Jacobian (its hybrid method can stall on a guess whose residual is
    already at the rounding floor, e.g. the three-tank after five horizons)."""
    try:
        return plant.steady_state(ua, x_guess=guess)
    except RuntimeError as err:
        x = np.asarray(guess, dtype=float).copy()
        for _ in range(20):
            f = np.asarray(plant.rhs(0.0, x, ua), dtype=float)
            moved = float(np.max(np.abs(f) / plant.scale)) * plant.horizon
            if moved <= 1e-9:
                return x
            try:
                x = x - np.linalg.solve(plant.jacobian(x, ua)[0], f)
            except np.linalg.LinAlgError:
                break
            if not np.all(np.isfinite(x)):
                break
        raise err


def _reference_levels(plant: Plant, excitation: Excitation) -> tuple[float, float]:
    """``(u_before, u_after)``: the step's levels; for other excitations the plant's
    ``u_init`` and ``u_nom`` (the nominal point the PRBS is spread around)."""
    if isinstance(excitation, Step):
        return excitation.levels(plant)
    return float(plant.u_init[0]), float(plant.u_nom[0])


def _evaluate(run: _Run, opt: CANMOptions) -> CANMResult:
    """Δ0 of one experiment under one reading (one operating point)."""
    t, y_true = run.t, run.y_true
    y_lin, eigs, x_op, u_op = run.linear(opt.point, opt.lin_x0)
    case = stability_case(eigs, opt.eig_tol)
    common = {
        "eigenvalues": eigs,
        "t": t,
        "u": run.u[:, 0],
        "y_true": y_true,
        "options": opt,
        "x_op": x_op,
        "u_op": u_op,
        "plant": run.plant.name,
        "excitation": getattr(run.excitation, "name", type(run.excitation).__name__),
    }
    if case == "unstable":
        return _evaluate_unstable(run, opt, common)
    settled = True
    t_end = float(t[-1])
    if opt.window == "settling":
        if case == "marginal":
            t_end = cycle_time(t, y_true, eigs)
        elif run.is_step:
            y_inf = float(run.plant.output(run.steady_state(run.u_after))[0])
            t_end, settled = settling_time(t, y_true, y_inf, opt.band)
        # a PRBS record never settles: its window is the whole record
    if t_end <= t[0]:
        t_end = float(t[min(1, t.size - 1)])  # a response already inside the band
    scale = _minmax(t, y_true, t_end) if opt.normalisation == "minmax" else None
    d = _ratio(t, y_true, y_lin, t_end, scale)
    return CANMResult(
        delta0=d,
        level=classify(d),
        case=case,
        t_f=t_end,
        y_lin=y_lin,
        settled=settled,
        **common,
    )


def _evaluate_unstable(
    run: _Run, opt: CANMOptions, common: dict[str, Any]
) -> CANMResult:
    """Eqs. 6-7: regions of the whole record, each with its own affine linearisation at
    the true state at its start."""
    t, u, x_true, y_true = run.t, run.u, run.x_true, run.y_true
    n_end = t.size - 1
    idx = np.unique(np.round(np.linspace(0, n_end, opt.n_regions + 1)).astype(int))
    scale = _minmax(t, y_true, float(t[-1])) if opt.normalisation == "minmax" else None
    y_lin = np.empty_like(y_true)
    y_lin[0] = y_true[0]
    parts = []
    for a, b in itertools.pairwise(idx):
        lin = linearize(run.plant, x_true[a], u[a], affine=True)
        seg = linear_response(lin, t[a : b + 1], u[a : b + 1], x_true[a]).y[:, 0]
        y_lin[a + 1 : b + 1] = seg[1:]
        with np.errstate(all="ignore"):
            parts.append(
                _ratio(t[a : b + 1], y_true[a : b + 1], seg, float(t[b]), scale)
            )
    region_d = np.asarray(parts)
    d = float(np.mean(region_d))
    return CANMResult(
        delta0=d,
        level=classify(d),
        case="unstable",
        t_f=float(t[-1]),
        y_lin=y_lin,
        region_bounds=t[idx].copy(),
        region_delta0=region_d,
        **common,
    )


# ---------------------------------------------------------------------------- public API


def _as_rng(
    rng: np.random.Generator | None, seed: int | None
) -> np.random.Generator | None:
    if rng is not None:
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy Generator, got {type(rng).__name__}")
        return rng
    return None if seed is None else np.random.default_rng(seed)


def delta0(
    plant: Plant,
    excitation: Excitation,
    options: CANMOptions | None = None,
    *,
    rng: np.random.Generator | None = None,
    seed: int | None = None,
) -> CANMResult:
    """Δ0 of ``plant`` under ``excitation`` (paper Eqs. 2-8, Table 1).

    Parameters
    ----------
    plant : Plant
        A SISO plant; its grid is ``0, dt, ..., horizon`` and it starts at ``x0``.
    excitation : Excitation
        ``Step()`` or ``PRBS()`` (fields left None take the plant's operating data).
    options : CANMOptions, optional
        The reading; default :class:`CANMOptions` ``()``.
    rng : numpy.random.Generator, optional
        Draws the PRBS; or give ``seed`` (``default_rng(seed)``). A step needs neither.
    seed : int, optional
        Seed of the PRBS generator when ``rng`` is not given.

    Returns
    -------
    CANMResult

    Raises
    ------
    CANMError
        If nothing is excited (a constant true response) or ``∫ y_true = 0``.
    SimulationError
        If the true plant cannot be integrated.
    """
    opt = CANMOptions() if options is None else options
    if not isinstance(opt, CANMOptions):
        raise TypeError(f"options must be CANMOptions, got {type(opt).__name__}")
    if not isinstance(plant, Plant):
        raise TypeError(f"plant must be a Plant, got {type(plant).__name__}")
    if not isinstance(excitation, Excitation):
        raise TypeError(
            f"excitation must be an Excitation, got {type(excitation).__name__}"
        )
    gen = _as_rng(rng, seed)
    t = time_grid(plant)
    u = np.asarray(excitation.sample(t, plant=plant, rng=gen), dtype=float)
    u_before, u_after = _reference_levels(plant, excitation)
    x0 = np.asarray(plant.x0, dtype=float)
    if opt.operating_inputs is None:
        return _evaluate(
            _Run(plant, excitation, t, u, x0, u_before, u_after, opt.rtol), opt
        )
    results = []
    for u_j in opt.operating_inputs:
        shift = u_j - u_before
        x0_j = _steady_from(plant, u_j, x0)
        run = _Run(
            plant, excitation, t, u + shift, x0_j, u_j, u_after + shift, opt.rtol
        )
        results.append(_evaluate(run, opt))
    d = float(np.mean([r.delta0 for r in results]))  # Eq. 3
    cases = {r.case for r in results}
    return dataclasses.replace(
        results[0],
        delta0=d,
        level=classify(d),
        case=cases.pop() if len(cases) == 1 else "mixed",
        points=tuple(results),
    )


def delta0_readings(
    plant: Plant,
    excitation: Excitation,
    readings: Sequence[CANMOptions],
    *,
    seed: int = 0,
) -> list[CANMResult | Exception]:
    """Δ0 of one experiment under each of ``readings`` (one operating point each).

    The true plant is simulated once, with the first reading's ``rtol``, and each
    linearisation once, so comparing many readings costs about one :func:`delta0`.
    ``operating_inputs`` is not applied. The PRBS is drawn with ``default_rng(seed)``.

    Returns
    -------
    list
        Per reading, its :class:`CANMResult`, or the error (:class:`CANMError`,
        ``RuntimeError``, ``LinAlgError``) where that reading cannot be evaluated.
    """
    t = time_grid(plant)
    u = np.asarray(excitation.sample(t, plant=plant, rng=np.random.default_rng(seed)))
    u_before, u_after = _reference_levels(plant, excitation)
    x0 = np.asarray(plant.x0, dtype=float)
    run = _Run(plant, excitation, t, u, x0, u_before, u_after, readings[0].rtol)
    out: list[CANMResult | Exception] = []
    for opt in readings:
        try:
            out.append(_evaluate(run, opt))
        except (CANMError, RuntimeError, np.linalg.LinAlgError) as err:
            out.append(err)
    return out


__all__ = [
    "CASES",
    "LEVELS",
    "LIN_X0",
    "NORMALISATIONS",
    "POINTS",
    "VALUE_RTOL",
    "WINDOWS",
    "CANMError",
    "CANMOptions",
    "CANMResult",
    "classify",
    "cycle_time",
    "delta0",
    "delta0_readings",
    "integral_to",
    "settling_time",
    "stability_case",
]
