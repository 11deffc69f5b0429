"""``Trajectory``: a sampled input/state/output record with time-first arrays."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray


class TrajectoryError(ValueError):
    """A trajectory's arrays are inconsistent (the message names the field)."""


def _as_float(name: str, a: ArrayLike) -> NDArray:
    try:
        return np.asarray(a, dtype=float)
    except (TypeError, ValueError) as err:
        raise TrajectoryError(f"{name} must be numeric: {err}") from None


def _as_2d(name: str, a: ArrayLike | None, n: int) -> NDArray | None:
    if a is None:
        return None
    arr = _as_float(name, a)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise TrajectoryError(
            f"{name} must be 1-D or 2-D (time first), got {arr.shape}"
        )
    if arr.shape[0] != n:
        raise TrajectoryError(
            f"{name} has {arr.shape[0]} samples but t has {n} (mismatched lengths)"
        )
    return arr


@dataclass(frozen=True)
class Trajectory:
    """Sampled record ``t (N,)``, ``u (N, n_u)``, ``x (N, n_x)`` or None, ``y (N, n_y)``.

    Inputs are zero-order held: ``u[k]`` acts on ``[t[k], t[k+1])``. ``x`` is None for
    measured data without states. ``meta`` carries provenance (plant, excitation, seed,
    noise) and free-form flags (``status`` of a simulated model: ``ok`` or ``diverged``).

    Parameters
    ----------
    t, u, y : array_like
        Time stamps (strictly increasing), inputs and outputs.
    x : array_like or None
        States.
    name : str
        A label.
    meta : mapping
        Provenance.
    allow_nonfinite : bool
        Allow NaN/inf in ``x`` and ``y`` (a diverged model's free run); default False.
    """

    t: NDArray
    u: NDArray
    y: NDArray
    x: NDArray | None = None
    name: str = ""
    meta: Mapping[str, Any] = field(default_factory=dict)
    allow_nonfinite: bool = False

    def __post_init__(self) -> None:
        t = _as_float("t", self.t)
        if t.ndim != 1 or t.size < 1:
            raise TrajectoryError(
                f"t must be a non-empty 1-D array, got shape {t.shape}"
            )
        if not np.all(np.isfinite(t)):
            raise TrajectoryError("t contains NaN or inf")
        if t.size > 1 and np.any(np.diff(t) <= 0):
            k = int(np.argmax(np.diff(t) <= 0)) + 1
            raise TrajectoryError(f"t is not strictly increasing at sample {k}")
        object.__setattr__(self, "t", t)
        n = t.size
        for name in ("u", "y", "x"):
            arr = _as_2d(name, getattr(self, name), n)
            if arr is not None:
                check = name == "u" or not self.allow_nonfinite
                if check and not np.all(np.isfinite(arr)):
                    k = int(np.argmax(~np.all(np.isfinite(arr), axis=1)))
                    raise TrajectoryError(f"{name} contains NaN or inf at sample {k}")
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "meta", dict(self.meta))

    # ------------------------------------------------------------------ views

    @property
    def n_samples(self) -> int:
        return self.t.size

    @property
    def n_inputs(self) -> int:
        return self.u.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.y.shape[1]

    @property
    def n_states(self) -> int:
        return 0 if self.x is None else self.x.shape[1]

    @property
    def dt(self) -> float:
        """The sample time; raises if the grid is not uniform (to 1e-9 relative)."""
        if self.n_samples < 2:
            raise TrajectoryError("a single sample has no sample time")
        d = np.diff(self.t)
        if np.ptp(d) > 1e-9 * np.abs(d).max():
            k = int(np.argmax(np.abs(d - d[0]) > 1e-9 * abs(d[0]))) + 1
            raise TrajectoryError(
                f"non-uniform sample time (first change at sample {k})"
            )
        return float(d.mean())

    @property
    def is_uniform(self) -> bool:
        try:
            _ = self.dt
        except TrajectoryError:
            return False
        return True

    def __getitem__(self, s: slice | NDArray) -> Trajectory:
        """Time slicing (a slice, or an index/boolean array along time)."""
        return replace(
            self,
            t=self.t[s],
            u=self.u[s],
            y=self.y[s],
            x=None if self.x is None else self.x[s],
        )

    def with_(self, **changes: Any) -> Trajectory:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def to_frame(self, names: Mapping[str, list[str]] | None = None) -> Any:
        """A pandas ``DataFrame`` with columns ``t, u*, x*, y*`` (or the given names)."""
        import pandas as pd

        names = dict(names or {})
        cols: dict[str, NDArray] = {"t": self.t}
        for key in ("u", "x", "y"):
            arr = getattr(self, key)
            if arr is None:
                continue
            labels = names.get(key) or [f"{key}{i}" for i in range(arr.shape[1])]
            for i, lab in enumerate(labels):
                cols[lab] = arr[:, i]
        return pd.DataFrame(cols)
