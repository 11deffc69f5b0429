"""Δ0 of one experiment: the true and the linearised responses under one excitation
(paper Eqs. 2-7), for one reading or many (the reasons: :mod:`nlsysid.canm`)."""

from __future__ import annotations

import dataclasses
import itertools
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nlsysid.canm.matrix import (
    NO_RESPONSE,
    UNDEFINED,
    CANMMatrix,
    assemble,
    input_streams,
    is_mimo,
    pair_input,
    reaches,
)
from nlsysid.canm.options import (
    CANMError,
    CANMOptions,
    CANMResult,
    NoResponseError,
    UnsettledWarning,
)
from nlsysid.canm.window import (
    classify,
    cycle_time,
    minmax_scale,
    ratio,
    settling_time,
    stability_case,
)
from nlsysid.linear import linear_response, linearize
from nlsysid.plants.base import Plant
from nlsysid.signals import Excitation, Step
from nlsysid.simulate import SimulationError, simulate, time_grid

# x0 counts as "at rest" under u when it would move by under this fraction of its scale
# over one horizon at its initial rate (see the module docstring)
_REST_FRACTION = 1e-3


# ---------------------------------------------------------------------------- one experiment


class _Run:
    """One true experiment (plant, grid, input, true response) shared by many readings.

    Caches steady states by input vector and linear responses by ``(point, lin_x0)``,
    so the interpretation search simulates each cell once. ``u_before`` and ``u_after``
    are the input vectors before and after the step (a float for a SISO plant);
    ``excited`` is the input whose column is reported (the stepped one of a MIMO pair).
    """

    def __init__(
        self,
        plant: Plant,
        excitation: Excitation,
        t: NDArray,
        u: NDArray,
        x0: NDArray,
        u_before: float | NDArray,
        u_after: float | NDArray,
        rtol: float,
        excited: int = 0,
    ) -> None:
        self.plant = plant
        self.excitation = excitation
        self.is_step = isinstance(excitation, Step)
        self.t = t
        self.u = u
        self.x0 = x0
        self.u_before = np.atleast_1d(np.asarray(u_before, dtype=float))
        self.u_after = np.atleast_1d(np.asarray(u_after, dtype=float))
        self.excited = excited
        traj = simulate(plant, t, u, x0, rtol=rtol)
        self.x_true = traj.x
        self.y_all = traj.y
        self._ss: dict[tuple[float, ...], NDArray] = {}
        self._lin: dict[tuple[str, str], tuple[NDArray, NDArray, NDArray, NDArray]] = {}

    def steady_state(self, u_level: NDArray) -> NDArray:
        key = tuple(float(v) for v in u_level)
        if key not in self._ss:
            self._ss[key] = _steady_from(self.plant, np.array(key), self.x0)
        return self._ss[key]

    def point(self, which: str) -> tuple[NDArray, NDArray]:
        if which == "final":
            return self.steady_state(self.u_after), self.u_after.copy()
        if which == "initial":
            return self.steady_state(self.u_before), self.u_before.copy()
        return self.x0.copy(), self.u[0].copy()

    def linear(
        self, which: str, lin_x0: str
    ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """``(y_lin, eigenvalues, x_op, u_op)`` of the linearisation at ``which``
        (``y_lin`` of every output, ``(N, n_y)``)."""
        key = (which, lin_x0)
        if key not in self._lin:
            x_op, u_op = self.point(which)
            lin = linearize(self.plant, x_op, u_op, affine=True)
            start = self.x0 if lin_x0 == "plant" else x_op
            y_lin = linear_response(lin, self.t, self.u, start).y
            self._lin[key] = (y_lin, lin.eigenvalues, x_op, u_op)
        return self._lin[key]


def _steady_from(plant: Plant, u_level: float | NDArray, x0: NDArray) -> NDArray:
    """Steady state under the input ``u_level`` (a float: a SISO plant's) near ``x0``
    (see the module docstring)."""
    ua = np.atleast_1d(np.asarray(u_level, dtype=float))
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


def _evaluate(run: _Run, opt: CANMOptions, output: int = 0) -> CANMResult:
    """Δ0 of one experiment's output ``output`` under one reading (one operating point)."""
    t, y_true = run.t, run.y_all[:, output]
    y_all, eigs, x_op, u_op = run.linear(opt.point, opt.lin_x0)
    y_lin = y_all[:, output]
    case = stability_case(eigs, opt.eig_tol)
    common = {
        "eigenvalues": eigs,
        "t": t,
        "u": run.u[:, run.excited],
        "y_true": y_true,
        "options": opt,
        "x_op": x_op,
        "u_op": u_op,
        "plant": run.plant.name,
        "excitation": getattr(run.excitation, "name", type(run.excitation).__name__),
    }
    if case == "unstable":
        return _evaluate_unstable(run, opt, output, common)
    settled = True
    t_end = float(t[-1])
    if opt.window == "settling":
        if case == "marginal":
            t_end = cycle_time(t, y_true, eigs)
        elif run.is_step:
            y_inf = float(run.plant.output(run.steady_state(run.u_after))[output])
            t_end, settled = settling_time(t, y_true, y_inf, opt.band)
        # a PRBS record never settles: its window is the whole record
    if t_end <= t[0]:
        t_end = float(t[min(1, t.size - 1)])  # a response already inside the band
    scale = minmax_scale(t, y_true, t_end) if opt.normalisation == "minmax" else None
    d = ratio(t, y_true, y_lin, t_end, scale)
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
    run: _Run, opt: CANMOptions, output: int, common: dict[str, Any]
) -> CANMResult:
    """Eqs. 6-7: regions of the whole record, each with its own affine linearisation at
    the true state at its start."""
    t, u, x_true, y_true = run.t, run.u, run.x_true, run.y_all[:, output]
    n_end = t.size - 1
    idx = np.unique(np.round(np.linspace(0, n_end, opt.n_regions + 1)).astype(int))
    scale = (
        minmax_scale(t, y_true, float(t[-1])) if opt.normalisation == "minmax" else None
    )
    y_lin = np.empty_like(y_true)
    y_lin[0] = y_true[0]
    parts = []
    for a, b in itertools.pairwise(idx):
        lin = linearize(run.plant, x_true[a], u[a], affine=True)
        seg = linear_response(lin, t[a : b + 1], u[a : b + 1], x_true[a]).y[:, output]
        y_lin[a + 1 : b + 1] = seg[1:]
        with np.errstate(all="ignore"):
            parts.append(
                ratio(t[a : b + 1], y_true[a : b + 1], seg, float(t[b]), scale)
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


def _warn_if_unsettled(plant: Plant, result: CANMResult, pair: str = "") -> CANMResult:
    """``result``, with an :class:`UnsettledWarning` first if its step response never
    entered the settling band to stay (its window is then the whole record)."""
    if not result.settled:
        warnings.warn(
            f"{plant.name}{pair}: the true step response has not settled within the horizon "
            f"({plant.horizon:g} {plant.time_unit}; band {result.options.band:g} of the "
            f"output change), so Δ0 = {result.delta0:.4g} is taken over the whole record, "
            "not Eq. 4's window [0, t_f]; lengthen the plant's horizon (e.g. "
            f"plant.replace(horizon={2 * plant.horizon:g})) until the response settles",
            UnsettledWarning,
            stacklevel=3,
        )
    return result


def _pair_cell(
    run: _Run, opt: CANMOptions, output: int, responds: bool
) -> CANMResult | tuple[str, str]:
    """Δ0 of one pair of a MIMO plant, or ``(case, note)`` where it has none."""
    if not responds:
        return NO_RESPONSE, ""
    try:
        r = _evaluate(run, opt, output)
    except NoResponseError:
        return NO_RESPONSE, ""
    except CANMError as err:
        return UNDEFINED, str(err)
    names = run.plant.input_names[run.excited], run.plant.output_names[output]
    return _warn_if_unsettled(run.plant, r, f" ({names[0]} -> {names[1]})")


def _delta0_matrix(
    plant: Plant,
    excitation: Excitation,
    opt: CANMOptions,
    gen: np.random.Generator | None,
) -> CANMMatrix:
    """Δ0 per input-output pair, one input excited at a time (:mod:`.matrix`)."""
    if opt.operating_inputs is not None:
        raise ValueError(
            f"{plant.name}: CANMOptions.operating_inputs (Eq. 3) gives one input level per "
            f"operating point, so it applies to SISO plants; this one has "
            f"{plant.n_inputs} inputs and {plant.n_outputs} outputs"
        )
    t = time_grid(plant)
    x0 = np.asarray(plant.x0, dtype=float)
    streams = input_streams(gen, plant.n_inputs)
    cells: list[list[CANMResult | tuple[str, str]]] = [
        [] for _ in range(plant.n_outputs)
    ]
    for j in range(plant.n_inputs):
        u, before, after = pair_input(plant, excitation, t, j, streams[j])
        run = _Run(plant, excitation, t, u, x0, before, after, opt.rtol, excited=j)
        lin = linearize(plant, *run.point(opt.point))
        responds = reaches(lin.A, lin.B, lin.C, lin.D, j)
        for i in range(plant.n_outputs):
            cells[i].append(_pair_cell(run, opt, i, bool(responds[i])))
    return assemble(plant, excitation, opt, cells)


def delta0(
    plant: Plant,
    excitation: Excitation,
    options: CANMOptions | None = None,
    *,
    rng: np.random.Generator | None = None,
    seed: int | None = None,
) -> CANMResult | CANMMatrix:
    """Δ0 of ``plant`` under ``excitation`` (paper Eqs. 2-8, Table 1).

    Parameters
    ----------
    plant : Plant
        Its grid is ``0, dt, ..., horizon`` and it starts at ``x0``. A plant with more
        than one input or output gets one Δ0 per input-output pair
        (:mod:`nlsysid.canm.matrix`).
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
    CANMResult or CANMMatrix
        A :class:`CANMResult` for a SISO plant; a :class:`CANMMatrix` (Δ0 per pair, the
        aggregate the maximum over the responding pairs) otherwise.

    Raises
    ------
    CANMError
        If nothing is excited (a constant true response) or ``∫ y_true = 0``; for a MIMO
        plant, if no pair responds.
    ValueError
        ``operating_inputs`` on a MIMO plant.
    SimulationError
        If the true plant cannot be integrated.

    Warns
    -----
    UnsettledWarning
        If a step response has not settled within the plant's horizon (the result's
        ``settled`` is then False; lengthen ``plant.horizon``).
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
    if is_mimo(plant):
        return _delta0_matrix(plant, excitation, opt, gen)
    t = time_grid(plant)
    u = np.asarray(excitation.sample(t, plant=plant, rng=gen), dtype=float)
    u_before, u_after = _reference_levels(plant, excitation)
    x0 = np.asarray(plant.x0, dtype=float)
    if opt.operating_inputs is None:
        return _warn_if_unsettled(
            plant,
            _evaluate(
                _Run(plant, excitation, t, u, x0, u_before, u_after, opt.rtol), opt
            ),
        )
    results = []
    for u_j in opt.operating_inputs:
        shift = u_j - u_before
        x0_j = _steady_from(plant, u_j, x0)
        run = _Run(
            plant, excitation, t, u + shift, x0_j, u_j, u_after + shift, opt.rtol
        )
        results.append(_warn_if_unsettled(plant, _evaluate(run, opt)))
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

    Raises
    ------
    ValueError
        If the plant is not SISO (the search compares with the paper's SISO tables).
    """
    if is_mimo(plant):
        raise ValueError(
            f"{plant.name}: the reading search is defined for SISO plants (paper Tables "
            f"5-6); this one has {plant.n_inputs} inputs and {plant.n_outputs} outputs "
            "(canm.delta0 gives its Δ0 per pair)"
        )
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
