"""NL2SQ's free parameters: which of the plant's, their admissible ranges, the start
guess, and the map between them and the optimiser's unknowns."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nlsysid.identify.base import IdentificationError


def parameter_names(plant: Any, params: Any) -> tuple[str, ...]:
    """The estimated parameters: ``params`` (a name or a list), default
    ``plant.greybox_params``; each must be a parameter of ``plant``, none twice."""
    if plant is None:
        raise IdentificationError(
            "nl2sq is a grey-box method: it needs the plant (model structure); "
            "got plant=None"
        )
    info = plant.param_info()
    if params is None:
        names = tuple(plant.greybox_params)
        if not names:
            raise IdentificationError(
                f"nl2sq: plant {plant.name!r} declares no grey-box parameters "
                "(greybox_params is empty); pass params=[...]"
            )
    else:
        names = (params,) if isinstance(params, str) else tuple(params)
    for n in names:
        if n not in info:
            raise IdentificationError(
                f"nl2sq: params names {n!r}, not a parameter of plant {plant.name!r}; its "
                f"parameters are {', '.join(info)}"
            )
    if len(set(names)) != len(names):
        raise IdentificationError(f"nl2sq: duplicate parameter names in {names}")
    return names


def parameter_bounds(
    plant: Any, names: tuple[str, ...], bounds: Any
) -> tuple[NDArray, NDArray, bool]:
    """``(lower, upper, bounded)``: each parameter's admissible range from the plant's
    metadata, narrowed by a ``bounds`` dict; ``bounded`` unless ``bounds`` is None."""
    info = plant.param_info()
    meta = [tuple(map(float, info[n]["bounds"])) for n in names]
    lo = np.array([b[0] for b in meta])
    hi = np.array([b[1] for b in meta])
    if bounds is None:
        return lo, hi, False
    if isinstance(bounds, str):  # "metadata" (the only string declared)
        return lo, hi, True
    for n, pair in bounds.items():
        if n not in names:
            raise IdentificationError(
                f"nl2sq: bounds given for {n!r}, which is not estimated ({names})"
            )
        try:
            a, c = (float(v) for v in pair)
        except (TypeError, ValueError):
            raise IdentificationError(
                f"nl2sq: bounds of {n!r} must be a pair [lo, hi], got {pair!r}"
            ) from None
        if not a < c:
            raise IdentificationError(f"nl2sq: bounds of {n!r} must have lo < hi")
        j = names.index(n)
        lo[j], hi[j] = max(lo[j], a), min(hi[j], c)
    return lo, hi, True


def check_initial_guess(
    guess: Mapping[str, Any] | None,
    names: tuple[str, ...],
    lower: NDArray,
    upper: NDArray,
) -> None:
    """Each explicit start value names an estimated parameter and lies strictly inside
    its range (the parameterisation cannot start on a bound)."""
    for n, v in (guess or {}).items():
        if n not in names:
            raise IdentificationError(
                f"nl2sq: initial_guess names {n!r}, which is not estimated ({names})"
            )
        j = names.index(n)
        if not lower[j] < float(v) < upper[j]:
            raise IdentificationError(
                f"nl2sq: initial_guess {n} = {float(v):g} lies outside its range "
                f"({lower[j]:g}, {upper[j]:g})"
            )


class Transform:
    """Map between the free vector ``q`` the optimiser sees and ``(theta, x0)``.

    Physical parameter ``j`` with a finite lower bound ``lo`` is ``theta = lo + (r - lo)
    exp(q)`` (``r`` the start value): the scale of every parameter is its own, so
    ``k0 = 7.2e10`` and ``E/R = 9980`` enter with columns of comparable size, and the
    admissible lower bound can never be crossed. Without a lower bound ``theta = r + |r|
    q``. Initial states are ``x0 = x0_ref + scale * q``. Upper bounds become bounds on
    ``q`` (for ``trf``).
    """

    def __init__(
        self,
        ref: NDArray,
        lower: NDArray,
        upper: NDArray,
        x0_ref: NDArray | None,
        x0_scale: NDArray | None,
    ) -> None:
        self.ref = ref
        self.lower = lower
        self.upper = upper
        self.log = np.isfinite(lower)
        self.lin_scale = np.where(np.abs(ref) > 0, np.abs(ref), 1.0)
        self.x0_ref = x0_ref
        self.x0_scale = x0_scale
        self.p = ref.size

    @property
    def n_free(self) -> int:
        """Length of ``q``: the parameters, then the estimated initial states."""
        return self.p + (0 if self.x0_ref is None else self.x0_ref.size)

    def theta(self, q: NDArray) -> NDArray:
        qp = q[: self.p]
        # both branches are evaluated; the unused one may overflow or be -inf + inf
        with np.errstate(all="ignore"):
            return np.where(
                self.log,
                self.lower
                + (self.ref - self.lower) * np.exp(np.where(self.log, qp, 0.0)),
                self.ref + self.lin_scale * qp,
            )

    def dtheta_dq(self, q: NDArray) -> NDArray:
        th = self.theta(q)
        with np.errstate(all="ignore"):
            return np.where(self.log, th - self.lower, self.lin_scale)

    def x0(self, q: NDArray) -> NDArray | None:
        if self.x0_ref is None:
            return None
        return self.x0_ref + self.x0_scale * q[self.p :]

    def q_bounds(self) -> tuple[NDArray, NDArray]:
        with np.errstate(divide="ignore", invalid="ignore"):
            hi_log = np.log((self.upper - self.lower) / (self.ref - self.lower))
        hi = np.where(self.log, hi_log, (self.upper - self.ref) / self.lin_scale)
        lo = np.where(self.log, -np.inf, (self.lower - self.ref) / self.lin_scale)
        k = 0 if self.x0_ref is None else self.x0_ref.size
        return (
            np.concatenate([lo, np.full(k, -np.inf)]),
            np.concatenate([hi, np.full(k, np.inf)]),
        )
