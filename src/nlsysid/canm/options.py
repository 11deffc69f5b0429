"""The reading of CANM's Eqs. 2-8 (:class:`CANMOptions`) and its result (:class:`CANMResult`).

The reasons for each choice and for the default reading are in :mod:`nlsysid.canm`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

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


class CANMError(ValueError):
    """Δ0 is undefined for this response (e.g. nothing is excited)."""


class NoResponseError(CANMError):
    """The true response is constant over the window: the output does not respond, so
    Δ0 (Eq. 2 under min-max scaling) is undefined."""


class UnsettledWarning(UserWarning):
    """The true step response has not settled within the plant's horizon, so Δ0 is taken
    over the whole record instead of Eq. 4's window ``[0, t_f]`` (lengthen the horizon)."""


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

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: names, reading, Δ0, class, case, window and point."""
        return {
            "plant": self.plant,
            "excitation": self.excitation,
            "reading": self.options.label,
            "delta0": float(self.delta0) if math.isfinite(self.delta0) else None,
            "level": self.level,
            "case": self.case,
            "t_f": float(self.t_f),
            "settled": bool(self.settled),
            "n_regions": self.n_regions,
            "n_points": len(self.points),
            "x_op": [float(v) for v in self.x_op],
            "u_op": [float(v) for v in self.u_op],
        }

    def summary(self) -> str:
        """One line: Δ0, its class and case, and the window."""
        window = "" if self.settled else ", not settled: the whole record"
        return (
            f"{self.plant} under {self.excitation}: Δ0 = {self.delta0:.4g} "
            f"({self.level}, {self.case}; t_f = {self.t_f:.5g}{window})"
        )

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
