"""Excitations: step (``u_init -> u_nom``) and PRBS, both zero-order held.

Excitations are frozen dataclasses with no hidden randomness: ``sample(t, plant=..., rng=...)``
draws from the ``numpy.random.Generator`` it is given. Fields left at ``None`` take the
plant's operating data (``u_init``, ``u_nom``, ``prbs_range``, ``prbs_period``), so one config
serves every plant.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from nlsysid.plants.base import Plant


class ExcitationError(ValueError):
    """An excitation is mis-specified (the message names the field)."""


@dataclass(frozen=True, kw_only=True)
class Excitation(ABC):
    """Input signal generator: ``sample(t, plant, rng) -> u (N, n_u)``."""

    name: ClassVar[str]

    @abstractmethod
    def sample(
        self, t: NDArray, *, plant: Plant, rng: np.random.Generator | None = None
    ) -> NDArray:
        """Input samples on the grid ``t`` (held constant between samples)."""


@dataclass(frozen=True, kw_only=True)
class Step(Excitation):
    """Step from ``u_init`` to ``u_final`` at ``t_step`` (paper: ``u_init -> u_nom``).

    Parameters
    ----------
    u_init, u_final : float or None
        Levels before and after the step; None takes the plant's ``u_init`` / ``u_nom``.
    t_step : float
        Time of the step in the plant's time unit, from the record's first sample
        (default 0: the input is ``u_final`` from the first sample, the paper's step
        records; the state starts at the plant's ``x0``).
    t_step_fraction : float or None
        The step time as a fraction of the record's length, in [0, 1), instead of
        ``t_step`` (which must then stay 0): one value for plants of different horizons
        (on a one-sample grid the step time is 0, so that sample takes ``u_final``).
        A step inside the record (e.g. 0.25) makes the input change within it, so a
        black-box model can learn the input's effect from a step record (at
        ``t_step = 0`` the input is constant: :mod:`nlsysid.excitation_order`).
    """

    name: ClassVar[str] = "step"
    u_init: float | None = None
    u_final: float | None = None
    t_step: float = 0.0
    t_step_fraction: float | None = None

    def __post_init__(self) -> None:
        for f in ("u_init", "u_final", "t_step", "t_step_fraction"):
            v = getattr(self, f)
            if v is not None and not math.isfinite(v):
                raise ExcitationError(f"step: {f} must be finite, got {v}")
        if self.t_step < 0:
            raise ExcitationError(
                f"step: t_step must be >= 0 (from the record's first sample), got "
                f"{self.t_step}"
            )
        if self.t_step_fraction is not None:
            if not 0.0 <= self.t_step_fraction < 1.0:
                raise ExcitationError(
                    "step: t_step_fraction must be in [0, 1), got "
                    f"{self.t_step_fraction}"
                )
            if self.t_step != 0.0:
                raise ExcitationError(
                    f"step: give t_step ({self.t_step}) or t_step_fraction "
                    f"({self.t_step_fraction}), not both"
                )

    def levels(self, plant: Plant) -> tuple[float, float]:
        lo = plant.u_init[0] if self.u_init is None else self.u_init
        hi = plant.u_nom[0] if self.u_final is None else self.u_final
        return float(lo), float(hi)

    def step_time(self, t: NDArray) -> float:
        """Time of the step after the first sample of the grid ``t``."""
        if self.t_step_fraction is None:
            return float(self.t_step)
        return self.t_step_fraction * float(t[-1] - t[0])

    def sample(
        self, t: NDArray, *, plant: Plant, rng: np.random.Generator | None = None
    ) -> NDArray:
        a, b = self.levels(plant)
        t = np.asarray(t, dtype=float)
        t_step = self.step_time(t)
        # a step at a nominal grid time (``k * dt``) lands on that sample despite rounding
        tol = 1e-9 * max(abs(t_step), float(t[-1] - t[0]))
        u = np.where(t - t[0] >= t_step - tol, b, a)
        return u[:, None]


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


@dataclass(frozen=True, kw_only=True)
class PRBS(Excitation):
    """Pseudo-random binary sequence between ``low`` and ``high``, held for ``clock_period``.

    Parameters
    ----------
    low, high : float or None
        The two levels; None takes the plant's ``prbs_range`` (paper Table 6).
    clock_period : float or None
        Minimum hold time between possible switches, in the plant's time unit; None takes
        the plant's ``prbs_period`` (chosen per plant relative to its settling time; the
        paper gives none).
    kind : {"random", "mls"}
        ``random`` (default): each clock interval takes ``low`` or ``high`` with
        probability 1/2, independently; ``mls``: a maximum-length LFSR sequence of
        ``mls_bits`` bits with a random start phase.
    mls_bits : int
        Register length for ``kind="mls"``.
    start : {"random", "low", "high", "nominal"}
        Level of the first clock interval (``nominal``: the plant's ``u_init`` for the
        first interval, then PRBS, so the record starts from the operating point).
    """

    name: ClassVar[str] = "prbs"
    low: float | None = None
    high: float | None = None
    clock_period: float | None = None
    kind: str = "random"
    mls_bits: int = 7
    start: str = "random"

    def __post_init__(self) -> None:
        if self.low is not None and self.high is not None and not self.low < self.high:
            raise ExcitationError(
                f"prbs: low ({self.low}) must be below high ({self.high})"
            )
        if self.clock_period is not None and not self.clock_period > 0:
            raise ExcitationError(
                f"prbs: clock_period must be positive, got {self.clock_period}"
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

    def levels(self, plant: Plant) -> tuple[float, float]:
        lo = plant.prbs_range[0] if self.low is None else self.low
        hi = plant.prbs_range[1] if self.high is None else self.high
        if not lo < hi:
            raise ExcitationError(f"prbs: low ({lo}) must be below high ({hi})")
        return float(lo), float(hi)

    def period(self, plant: Plant) -> float:
        return float(
            plant.prbs_period if self.clock_period is None else self.clock_period
        )

    def sample(
        self, t: NDArray, *, plant: Plant, rng: np.random.Generator | None = None
    ) -> NDArray:
        if rng is None:
            raise ExcitationError("prbs: a numpy Generator (rng) is required")
        lo, hi = self.levels(plant)
        t = np.asarray(t, dtype=float)
        period = self.period(plant)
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
            u[k == 0] = plant.u_init[0]
        return u[:, None]
