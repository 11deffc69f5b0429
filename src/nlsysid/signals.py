"""Excitations: step (``u_init -> u_nom``) and PRBS, both zero-order held, one column per
input.

Excitations are frozen dataclasses with no hidden randomness: ``sample(t, plant=..., rng=...)``
draws from the ``numpy.random.Generator`` it is given and returns ``u (N, n_u)``. Fields left
at ``None`` take the plant's operating data (``u_init``, ``u_nom``,
:meth:`~nlsysid.plants.base.Plant.prbs_range_of`,
:meth:`~nlsysid.plants.base.Plant.prbs_period_of`), so one config serves every plant.

Per input
---------
A level, step time or clock period is one number shared by every input, or a list with one
value per input (``PRBS(low=[2.6, 3.1])``; Hydra: ``excitation.low=[2.6,3.1]``). A list of
the wrong length, inverted levels or an unknown input are errors that name the field and the
input (``prbs: low[1] (V) (3.4) must be below high[1] (V) (3.3)``), raised by
:meth:`Excitation.check` before any draw or simulation (``nlsysid.config.build`` calls it).

Random streams
--------------
Input 0 draws from ``rng`` itself, exactly as a one-input PRBS always has: every SISO signal,
and the generator's state after it, are unchanged. Inputs ``1 .. n_u - 1`` draw from the
children ``rng.spawn(n_u - 1)`` (numpy's ``SeedSequence`` spawning), in input order:
independent of input 0 and of each other, and reproducible for a generator made from a seed
(``default_rng(seed)``). A one-input plant spawns nothing. Spawning advances the
generator's spawn counter, so a second ``sample`` from the same generator draws new streams
for every input, as it does for input 0.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from nlsysid.plants.base import Plant

#: a field given for every input at once (a number) or one value per input
PerInput = float | tuple[float, ...]


class ExcitationError(ValueError):
    """An excitation is mis-specified (the message names the field and the input)."""


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(
        v, bool
    )


def _normalise(kind: str, field: str, value: Any) -> Any:
    """None, a number, or a tuple of numbers (Hydra's list or ListConfig -> tuple)."""
    if value is None or _is_number(value):
        return value
    if isinstance(value, str) or not isinstance(value, Sequence | np.ndarray):
        raise ExcitationError(
            f"{kind}: {field} must be a number or a list of numbers, one per input, "
            f"got {value!r}"
        )
    items = tuple(value)
    if not items:
        raise ExcitationError(f"{kind}: {field} is an empty list (one value per input)")
    for i, v in enumerate(items):
        if not _is_number(v):
            raise ExcitationError(f"{kind}: {field}[{i}] must be a number, got {v!r}")
    return tuple(float(v) for v in items)


def _items(value: Any) -> list[tuple[str, float]]:
    """``(index label, value)`` of a normalised field: ``[("", v)]`` for a number."""
    if value is None:
        return []
    if isinstance(value, tuple):
        return [(f"[{i}]", v) for i, v in enumerate(value)]
    return [("", value)]


def _per_input(kind: str, field: str, value: Any, plant: Plant) -> list[Any]:
    """The field's value for each of the plant's inputs (None where it is None)."""
    n_u = plant.n_inputs
    if not isinstance(value, tuple):
        return [value] * n_u
    if len(value) != n_u:
        raise ExcitationError(
            f"{kind}: {field} has {len(value)} values, one per input expected: "
            f"{plant.name} has {n_u} ({', '.join(plant.input_names)})"
        )
    return list(value)


def _label(field: str, j: int, plant: Plant, value: Any) -> str:
    """``field`` (a shared value on a one-input plant), else ``field[j] (name)``."""
    if plant.n_inputs == 1 and not isinstance(value, tuple):
        return field
    return f"{field}[{j}] ({plant.input_names[j]})"


def _one_input(kind: str, plant: Plant) -> None:
    if plant.n_inputs != 1:
        raise ExcitationError(
            f"{kind}: levels() and period() are a one-input plant's; {plant.name} has "
            f"{plant.n_inputs} inputs ({', '.join(plant.input_names)}): use "
            "levels_of(plant, j), level_table(plant) or period_of(plant, j)"
        )


@dataclass(frozen=True, kw_only=True)
class Excitation(ABC):
    """Input signal generator: ``sample(t, plant, rng) -> u (N, n_u)``."""

    name: ClassVar[str]

    @abstractmethod
    def sample(
        self, t: NDArray, *, plant: Plant, rng: np.random.Generator | None = None
    ) -> NDArray:
        """Input samples on the grid ``t`` (held constant between samples)."""

    def check(self, plant: Plant) -> None:  # noqa: B027 - optional hook
        """Raise :class:`ExcitationError` if the excitation cannot drive ``plant`` (a
        per-input list of the wrong length, inverted levels); nothing is drawn."""


class TwoLevels:
    """An excitation with two levels per input (a step's before and after, a PRBS's low
    and high): :meth:`level_table` and the one-input :meth:`levels` from ``levels_of``."""

    name: ClassVar[str]

    def levels_of(self, plant: Plant, j: int) -> tuple[float, float]:
        """Input ``j``'s two levels."""
        raise NotImplementedError

    def level_table(self, plant: Plant) -> NDArray:
        """``(2, n_u)``: every input's first (row 0) and second (row 1) level."""
        return np.array([self.levels_of(plant, j) for j in range(plant.n_inputs)]).T

    def levels(self, plant: Plant) -> tuple[float, float]:
        """The two levels of a one-input plant (:meth:`levels_of` for several)."""
        _one_input(self.name, plant)
        return self.levels_of(plant, 0)


@dataclass(frozen=True, kw_only=True)
class Step(TwoLevels, Excitation):
    """Step from ``u_init`` to ``u_final`` at ``t_step`` (paper: ``u_init -> u_nom``).

    Parameters
    ----------
    u_init, u_final : float, list of float (one per input) or None
        Levels before and after the step; None takes the plant's ``u_init`` / ``u_nom``.
    t_step : float or list of float (one per input)
        Time of the step in the plant's time unit, from the record's first sample
        (default 0: the input is ``u_final`` from the first sample, the paper's step
        records; the state starts at the plant's ``x0``). A list steps each input at its
        own time.
    t_step_fraction : float, list of float or None
        The step time as a fraction of the record's length, in [0, 1), instead of
        ``t_step`` (which must then stay 0): one value for plants of different horizons
        (on a one-sample grid the step time is 0, so that sample takes ``u_final``).
        A step inside the record (e.g. 0.25) makes the input change within it, so a
        black-box model can learn the input's effect from a step record (at
        ``t_step = 0`` the input is constant: :mod:`nlsysid.excitation_order`).
    inputs : list of int or str, or None
        The inputs that step (0-based indices or names, e.g. ``[1]`` or ``["V"]``); the
        others are held at their ``u_init`` level for the whole record (a step in one
        input at a time, the others held: CANM's MIMO steps). None: every input steps.
    """

    name: ClassVar[str] = "step"
    u_init: PerInput | None = None
    u_final: PerInput | None = None
    t_step: PerInput = 0.0
    t_step_fraction: PerInput | None = None
    inputs: tuple[int | str, ...] | None = None

    def __post_init__(self) -> None:
        for f in ("u_init", "u_final", "t_step", "t_step_fraction"):
            object.__setattr__(self, f, _normalise("step", f, getattr(self, f)))
            for idx, v in _items(getattr(self, f)):
                if not math.isfinite(v):
                    raise ExcitationError(f"step: {f}{idx} must be finite, got {v}")
        for idx, v in _items(self.t_step):
            if v < 0:
                raise ExcitationError(
                    f"step: t_step{idx} must be >= 0 (from the record's first sample), "
                    f"got {v}"
                )
        if self.t_step_fraction is not None:
            for idx, v in _items(self.t_step_fraction):
                if not 0.0 <= v < 1.0:
                    raise ExcitationError(
                        f"step: t_step_fraction{idx} must be in [0, 1), got {v}"
                    )
            if any(v != 0.0 for _, v in _items(self.t_step)):
                raise ExcitationError(
                    f"step: give t_step ({self.t_step}) or t_step_fraction "
                    f"({self.t_step_fraction}), not both"
                )
        if self.inputs is not None:
            sel = self.inputs
            if isinstance(sel, str | int) or not isinstance(sel, Sequence):
                sel = (sel,)  # one input, e.g. excitation.inputs=V
            sel = tuple(sel)
            if not sel or not all(
                isinstance(s, str) or (isinstance(s, int) and not isinstance(s, bool))
                for s in sel
            ):
                raise ExcitationError(
                    "step: inputs must be a non-empty list of input indices (0-based) "
                    f"or names, got {self.inputs!r}"
                )
            object.__setattr__(self, "inputs", sel)

    def stepped(self, plant: Plant) -> tuple[int, ...]:
        """Indices of the inputs that step (all, or those of ``inputs``), ascending."""
        if self.inputs is None:
            return tuple(range(plant.n_inputs))
        names = plant.input_names
        out: list[int] = []
        for i, s in enumerate(self.inputs):
            j = names.index(s) if isinstance(s, str) and s in names else s
            if not isinstance(j, int) or not 0 <= j < plant.n_inputs:
                raise ExcitationError(
                    f"step: inputs[{i}] = {s!r} is not an input of {plant.name} "
                    f"(indices 0..{plant.n_inputs - 1} or names {', '.join(names)})"
                )
            if j in out:
                raise ExcitationError(f"step: inputs[{i}] repeats input {names[j]}")
            out.append(j)
        return tuple(sorted(out))

    def levels_of(self, plant: Plant, j: int) -> tuple[float, float]:
        """Input ``j``'s levels ``(before, after)`` (a held input: its ``u_init`` twice)."""
        before = _per_input("step", "u_init", self.u_init, plant)[j]
        after = _per_input("step", "u_final", self.u_final, plant)[j]
        lo = plant.u_init[j] if before is None else before
        hi = plant.u_nom[j] if after is None else after
        if j not in self.stepped(plant):
            hi = lo
        return float(lo), float(hi)

    def step_times(self, t: NDArray, plant: Plant) -> NDArray:
        """Each input's step time after the first sample of the grid ``t``, ``(n_u,)``."""
        if self.t_step_fraction is None:
            times = _per_input("step", "t_step", self.t_step, plant)
            return np.array([float(v) for v in times])
        span = float(t[-1] - t[0])
        fracs = _per_input("step", "t_step_fraction", self.t_step_fraction, plant)
        return np.array([f * span for f in fracs])

    def check(self, plant: Plant) -> None:
        self.level_table(plant)
        self.step_times(np.zeros(1), plant)

    def sample(
        self, t: NDArray, *, plant: Plant, rng: np.random.Generator | None = None
    ) -> NDArray:
        levels = self.level_table(plant)
        t = np.asarray(t, dtype=float)
        times = self.step_times(t, plant)
        cols = []
        for j, t_step in enumerate(times):
            # a step at a nominal grid time (``k * dt``) lands on that sample despite
            # rounding
            tol = 1e-9 * max(abs(t_step), float(t[-1] - t[0]))
            cols.append(np.where(t - t[0] >= t_step - tol, levels[1, j], levels[0, j]))
        return np.column_stack(cols)


#: feedback taps of a maximum-length LFSR per register length
MLS_TAPS: dict[int, tuple[int, ...]] = {
    5: (5, 3),
    6: (6, 5),
    7: (7, 6),
    8: (8, 6, 5, 4),
    9: (9, 5),
    10: (10, 7),
    11: (11, 9),
}


def _mls(n_bits: int, length: int, rng: np.random.Generator) -> NDArray:
    """A maximum-length LFSR sequence (period 2**n_bits - 1) from a random non-zero seed."""
    taps = MLS_TAPS
    if n_bits not in taps:
        raise ExcitationError(
            f"prbs: mls_bits must be one of {sorted(taps)}, got {n_bits}"
        )
    state = int(rng.integers(1, 2**n_bits))
    out = np.empty(length, dtype=bool)
    for i in range(length):
        bit = 0
        for tap in taps[n_bits]:
            bit ^= (state >> (n_bits - tap)) & 1
        out[i] = state & 1
        state = (state >> 1) | (bit << (n_bits - 1))
    return out


def _streams(rng: np.random.Generator, n: int) -> list[np.random.Generator]:
    """``rng`` for input 0, then ``rng.spawn(n - 1)`` (see the module docstring)."""
    if n == 1:
        return [rng]
    try:
        return [rng, *rng.spawn(n - 1)]
    except (AttributeError, TypeError) as exc:
        raise ExcitationError(
            f"prbs: inputs 1..{n - 1} draw from rng.spawn(); this generator cannot "
            f"spawn ({exc}); use numpy.random.default_rng(seed)"
        ) from exc


@dataclass(frozen=True, kw_only=True)
class PRBS(TwoLevels, Excitation):
    """Pseudo-random binary sequence between ``low`` and ``high``, held for ``clock_period``.

    Parameters
    ----------
    low, high : float, list of float (one per input) or None
        The two levels; None takes the plant's ``prbs_range_of(j)`` (paper Table 6).
    clock_period : float, list of float or None
        Minimum hold time between possible switches, in the plant's time unit; None takes
        the plant's ``prbs_period_of(j)`` (chosen per plant relative to its settling
        time; the paper gives none).
    kind : {"random", "mls"}
        ``random`` (default): each clock interval takes ``low`` or ``high`` with
        probability 1/2, independently; ``mls``: a maximum-length LFSR sequence of
        ``mls_bits`` bits with a random start phase. Shared by every input, each from
        its own stream (module docstring).
    mls_bits : int
        Register length for ``kind="mls"``.
    start : {"random", "low", "high", "nominal"}
        Level of the first clock interval (``nominal``: the plant's ``u_init`` for the
        first interval, then PRBS, so the record starts from the operating point).
    """

    name: ClassVar[str] = "prbs"
    low: PerInput | None = None
    high: PerInput | None = None
    clock_period: PerInput | None = None
    kind: str = "random"
    mls_bits: int = 7
    start: str = "random"

    def __post_init__(self) -> None:
        for f in ("low", "high", "clock_period"):
            object.__setattr__(self, f, _normalise("prbs", f, getattr(self, f)))
        lo, hi = self.low, self.high
        if isinstance(lo, tuple) and isinstance(hi, tuple) and len(lo) != len(hi):
            raise ExcitationError(
                f"prbs: low has {len(lo)} values and high {len(hi)} (one per input)"
            )
        if lo is not None and hi is not None:
            n = max(len(v) if isinstance(v, tuple) else 1 for v in (lo, hi))
            los = lo if isinstance(lo, tuple) else (lo,) * n
            his = hi if isinstance(hi, tuple) else (hi,) * n
            shared = not isinstance(lo, tuple) and not isinstance(hi, tuple)
            for j, (a, b) in enumerate(zip(los, his, strict=True)):
                if not a < b:
                    idx = "" if shared else f"[{j}]"
                    raise ExcitationError(
                        f"prbs: low{idx} ({a}) must be below high{idx} ({b})"
                    )
        for idx, v in _items(self.clock_period):
            if not v > 0:
                raise ExcitationError(
                    f"prbs: clock_period{idx} must be positive, got {v}"
                )
        if self.kind not in ("random", "mls"):
            raise ExcitationError(
                f"prbs: kind must be 'random' or 'mls', got {self.kind!r}"
            )
        if self.start not in ("random", "low", "high", "nominal"):
            raise ExcitationError(f"prbs: unknown start {self.start!r}")
        if self.kind == "mls" and self.mls_bits not in MLS_TAPS:
            raise ExcitationError(
                f"prbs: mls_bits must be one of {sorted(MLS_TAPS)}, got {self.mls_bits!r}"
            )

    def levels_of(self, plant: Plant, j: int) -> tuple[float, float]:
        """Input ``j``'s levels ``(low, high)``."""
        low = _per_input("prbs", "low", self.low, plant)[j]
        high = _per_input("prbs", "high", self.high, plant)[j]
        lo = plant.prbs_range_of(j)[0] if low is None else low
        hi = plant.prbs_range_of(j)[1] if high is None else high
        if not lo < hi:
            raise ExcitationError(
                f"prbs: {_label('low', j, plant, self.low)} ({lo}) must be below "
                f"{_label('high', j, plant, self.high)} ({hi})"
            )
        return float(lo), float(hi)

    def period_of(self, plant: Plant, j: int) -> float:
        """Input ``j``'s clock period."""
        clock = _per_input("prbs", "clock_period", self.clock_period, plant)[j]
        return float(plant.prbs_period_of(j) if clock is None else clock)

    def period(self, plant: Plant) -> float:
        """The clock period of a one-input plant (:meth:`period_of` for several)."""
        _one_input("prbs", plant)
        return self.period_of(plant, 0)

    def check(self, plant: Plant) -> None:
        self.level_table(plant)
        for j in range(plant.n_inputs):
            self.period_of(plant, j)

    def _column(
        self,
        t: NDArray,
        levels: NDArray,
        period: float,
        rng: np.random.Generator,
        u_start: float,
    ) -> NDArray:
        """One input's PRBS on ``t`` (``levels``: its low and high)."""
        lo, hi = levels
        # tiny offset so that sample times that are exact multiples land in the new interval
        k = np.floor((t - t[0]) / period + 1e-9).astype(int)
        n_int = int(k[-1]) + 1
        if self.kind == "random":
            bits = rng.integers(0, 2, size=n_int).astype(bool)
        else:
            bits = _mls(self.mls_bits, n_int, rng)
        if self.start in ("low", "high"):
            bits[0] = self.start == "high"
        u = np.where(bits[k], hi, lo)
        if self.start == "nominal":
            u[k == 0] = u_start
        return u

    def sample(
        self, t: NDArray, *, plant: Plant, rng: np.random.Generator | None = None
    ) -> NDArray:
        if rng is None:
            raise ExcitationError("prbs: a numpy Generator (rng) is required")
        levels = self.level_table(plant)
        periods = [self.period_of(plant, j) for j in range(plant.n_inputs)]
        t = np.asarray(t, dtype=float)
        streams = _streams(rng, plant.n_inputs)
        cols = [
            self._column(t, levels[:, j], periods[j], streams[j], plant.u_init[j])
            for j in range(plant.n_inputs)
        ]
        return np.column_stack(cols)
