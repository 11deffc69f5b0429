"""Simulation under exact zero-order hold, segment by segment between input switches.

Each interval on which the input is constant is integrated as one initial-value problem
with a stiff-capable solver and the analytic Jacobian, and the states are read exactly on
the sample grid (``t_eval``). The same integrator runs identified continuous-time models
(:func:`integrate_zoh`), where blowing up is a result (``status="diverged"``), not an error.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from nlsysid.data import Trajectory, TrajectoryError


class SimulatedPlant(Protocol):
    """What the simulator reads of a plant (:class:`nlsysid.plants.base.Plant` has it).

    Structural, so that this module does not import the plants: their
    :meth:`~nlsysid.plants.base.Plant.steady_state` settles the plant with
    :func:`simulate`.
    """

    name: str
    x0: tuple[float, ...]
    dt: float
    horizon: float

    @property
    def n_states(self) -> int: ...
    @property
    def n_inputs(self) -> int: ...
    @property
    def scale(self) -> NDArray: ...
    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray: ...
    def jacobian_x(self, x: NDArray, u: NDArray) -> NDArray: ...
    def output(self, x: ArrayLike) -> NDArray: ...
    def check_input(self, u: ArrayLike, *, where: str = "u") -> None: ...
    def check_state(self, x: NDArray) -> None: ...


class SimulationError(RuntimeError):
    """The integration of a true plant failed (the message names plant, time and state)."""


#: a state beyond this magnitude (or NaN) stops the integration as blown up; without it
#: LSODA never returns from a finite-time blow-up (its steps shrink to the float spacing)
STATE_LIMIT = 1e100


def switch_segments(u: NDArray) -> list[tuple[int, int]]:
    """Index ranges ``[a, b)`` of samples on which ``u`` stays constant."""
    if len(u) == 0:
        return []
    change = np.any(np.diff(u, axis=0) != 0, axis=1)
    starts = np.concatenate([[0], np.flatnonzero(change) + 1])
    ends = np.concatenate([starts[1:], [len(u)]])
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def integrate_zoh(
    f: Callable[[float, NDArray, NDArray], NDArray],
    t: NDArray,
    u: NDArray,
    x0: NDArray,
    *,
    jac: Callable[[NDArray, NDArray], NDArray] | None = None,
    method: str = "LSODA",
    rtol: float = 1e-8,
    atol: float | NDArray = 1e-10,
    bound: float | NDArray | None = None,
    max_seconds: float | None = None,
) -> tuple[NDArray, str, str]:
    """Integrate ``dx/dt = f(t, x, u)`` with ``u`` held on each interval of ``t``.

    Parameters
    ----------
    f : callable
        ``f(t, x, u) -> dx/dt``.
    t : ndarray (N,)
        Sample times.
    u : ndarray (N, n_u)
        Inputs; ``u[k]`` acts on ``[t[k], t[k+1])``.
    x0 : ndarray (n_x,)
        State at ``t[0]``.
    jac : callable, optional
        ``jac(x, u) -> df/dx``.
    method, rtol, atol :
        Passed to :func:`scipy.integrate.solve_ivp`.
    bound : float or ndarray, optional
        Stop with ``status="diverged"`` when any ``|x_i|`` exceeds it (a terminal event).
    max_seconds : float, optional
        Wall-clock budget; past it the run stops with ``status="diverged"``.

    Returns
    -------
    x : ndarray (N, n_x)
        States on the grid; rows after a failure are NaN.
    status : {"ok", "diverged", "failed"}
    message : str
        Empty when ok; otherwise where and why it stopped.
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    x = np.full((t.size, np.size(x0)), np.nan)
    x[0] = x0
    xk = np.asarray(x0, dtype=float).copy()
    events = _stop_events(bound, max_seconds, time.perf_counter())
    for a, b in switch_segments(u):
        t_end_idx = b if b < t.size else t.size - 1
        if t_end_idx <= a:
            continue
        ts = t[a : t_end_idx + 1]
        # the last point the solver evaluated, so that a failure can name its time and state
        last: list = [float(ts[0]), xk]
        fun, kw = _segment_rhs(f, jac, method, u[a], last)
        try:
            with np.errstate(all="ignore"):
                sol = solve_ivp(
                    fun,
                    (ts[0], ts[-1]),
                    xk,
                    method=method,
                    t_eval=ts,
                    rtol=rtol,
                    atol=atol,
                    events=events or None,
                    **kw,
                )
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as err:
            x_last = np.array2string(np.asarray(last[1], dtype=float), precision=5)
            msg = f"solver error at t={last[0]:g} with x={x_last}: {err}"
            return x, "diverged", msg
        n_got = sol.y.shape[1]
        if n_got:
            x[a : a + n_got] = sol.y.T
        if sol.status == 1 or n_got < ts.size or not np.all(np.isfinite(sol.y)):
            t_fail = float(sol.t[-1]) if sol.t.size else float(ts[0])
            x_fail = sol.y[:, -1] if n_got else xk
            status = "diverged" if sol.status == 1 else "failed"
            return (
                x,
                status,
                (
                    f"stopped at t={t_fail:g} with x={np.array2string(x_fail, precision=5)}: "
                    f"{sol.message}"
                ),
            )
        xk = sol.y[:, -1]
    return x, "ok", ""


def _segment_rhs(
    f: Callable[[float, NDArray, NDArray], NDArray],
    jac: Callable[[NDArray, NDArray], NDArray] | None,
    method: str,
    uk: NDArray,
    last: list,
) -> tuple[Callable[[float, NDArray], NDArray], dict]:
    """The solver's right-hand side (and Jacobian keyword) on one hold interval under
    the input ``uk``; both record the point they were called at in ``last``."""

    def fun(tt: float, xx: NDArray) -> NDArray:
        last[0], last[1] = tt, xx
        if not np.abs(xx).max() < STATE_LIMIT:
            raise FloatingPointError("the state blew up (or became NaN)")
        return f(tt, xx, uk)

    kw: dict = {}
    if jac is not None and method in ("LSODA", "BDF", "Radau"):

        def jac_k(tt: float, xx: NDArray) -> NDArray:
            last[0], last[1] = tt, xx
            return jac(xx, uk)

        kw["jac"] = jac_k
    return fun, kw


def _stop_events(
    bound: float | NDArray | None, max_seconds: float | None, t_start: float
) -> list[Callable[[float, NDArray], float]]:
    """Terminal events: a state beyond ``bound``, and the wall-clock budget
    ``max_seconds`` from ``t_start`` running out."""
    events = []
    if bound is not None:
        bnd = np.asarray(bound, dtype=float)

        def blow(tt: float, xx: NDArray) -> float:
            if not np.all(np.isfinite(xx)):
                return -1.0
            return float(np.min(bnd - np.abs(xx)))

        blow.terminal = True  # type: ignore[attr-defined]
        events.append(blow)
    if max_seconds is not None:
        deadline = t_start + max_seconds

        def late(tt: float, xx: NDArray) -> float:
            return deadline - time.perf_counter()

        late.terminal = True  # type: ignore[attr-defined]
        events.append(late)
    return events


def simulate(
    plant: SimulatedPlant,
    t: ArrayLike,
    u: ArrayLike,
    x0: ArrayLike | None = None,
    *,
    method: str = "LSODA",
    rtol: float = 1e-8,
    atol: float | None = None,
    check_input: bool = True,
    meta: dict | None = None,
) -> Trajectory:
    """Simulate a true plant under zero-order hold and return its ``Trajectory``.

    Parameters
    ----------
    plant : Plant
        The plant.
    t : array_like (N,)
        Sample grid (strictly increasing).
    u : array_like (N,) or (N, n_u)
        Inputs, held constant between samples.
    x0 : array_like, optional
        Initial state; default ``plant.x0``.
    method, rtol, atol :
        Solver settings; ``atol`` defaults to ``1e-10 * plant.scale``.
    check_input : bool
        Apply :meth:`Plant.check_input` (error outside the admissible range, warning
        outside the operating range).

    Raises
    ------
    SimulationError
        If the integration fails; the message names the plant, the time and the state.
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    if t.ndim != 1 or t.size < 1 or not np.all(np.isfinite(t)):
        raise TrajectoryError(f"{plant.name}: t must be a finite, non-empty 1-D grid")
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0)) + 1
        raise TrajectoryError(
            f"{plant.name}: t is not strictly increasing at sample {k}"
        )
    if u.ndim == 1:
        u = u[:, None]
    if u.shape != (t.size, plant.n_inputs):
        raise ValueError(
            f"{plant.name}: u has shape {u.shape}, expected ({t.size}, {plant.n_inputs})"
        )
    if check_input:
        plant.check_input(u)
    x0 = np.asarray(plant.x0 if x0 is None else x0, dtype=float)
    if x0.shape != (plant.n_states,):
        raise ValueError(
            f"{plant.name}: x0 has shape {x0.shape}, expected ({plant.n_states},)"
        )
    if not np.all(np.isfinite(x0)):
        raise ValueError(f"{plant.name}: x0 contains NaN or inf: {x0}")
    plant.check_state(x0)
    atol_arr = 1e-10 * plant.scale if atol is None else atol
    x, status, msg = integrate_zoh(
        plant.rhs,
        t,
        u,
        x0,
        jac=plant.jacobian_x,
        method=method,
        rtol=rtol,
        atol=atol_arr,
    )
    if status != "ok":
        raise SimulationError(f"{plant.name}: integration failed; {msg}")
    return Trajectory(
        t=t, u=u, x=x, y=plant.output(x), name=plant.name, meta=dict(meta or {})
    )


def time_grid(
    plant: SimulatedPlant, horizon: float | None = None, dt: float | None = None
) -> NDArray:
    """The sample grid ``0, dt, ..., horizon`` in the plant's time unit (plant defaults)."""
    dt = plant.dt if dt is None else float(dt)
    horizon = plant.horizon if horizon is None else float(horizon)
    if not dt > 0:
        raise ValueError(f"{plant.name}: sample time dt must be positive, got {dt}")
    if horizon < dt:
        raise ValueError(
            f"{plant.name}: horizon ({horizon}) is shorter than one sample (dt = {dt})"
        )
    n = int(np.floor(horizon / dt + 1e-9)) + 1
    return np.arange(n) * dt


def simulate_excitation(
    plant: SimulatedPlant,
    excitation: object,
    *,
    rng: np.random.Generator | None = None,
    horizon: float | None = None,
    dt: float | None = None,
    x0: ArrayLike | None = None,
    **kwargs: object,
) -> Trajectory:
    """Simulate ``plant`` under ``excitation`` (a :class:`nlsysid.signals.Excitation`) on
    its default grid (or ``horizon``/``dt``) from ``x0`` (default ``plant.x0``)."""
    t = time_grid(plant, horizon, dt)
    u = excitation.sample(t, plant=plant, rng=rng)  # type: ignore[attr-defined]
    meta = {"plant": plant.name, "excitation": getattr(excitation, "name", "")}
    return simulate(plant, t, u, x0, meta=meta, **kwargs)  # type: ignore[arg-type]
