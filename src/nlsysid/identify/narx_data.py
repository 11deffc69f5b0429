"""Lagged regressors shared by the ARX baseline and N3ARX (paper §3.3, Eq. 27).

A NARX model predicts the output from its own past and the input's past,

.. math::

    y(t) = F\\big(y(t-1), \\dots, y(t-n_a),\\; u(t-n_k), \\dots, u(t-n_k-n_b+1)\\big),

with ``F`` linear (ARX) or a one-hidden-layer ReLU network (N3ARX). Eq. 27 of the paper
includes ``u(t)`` (``n_k = 0``). Under the project's zero-order-hold convention ``u[k]``
acts on ``[t_k, t_{k+1})`` while ``y[k] = h(x(t_k))`` is read at the start of that
interval, so for the strictly proper plants of the paper ``u[k]`` carries no information
about ``y[k]``; the default delay is therefore ``n_k = 1`` (``n_k = 0`` reproduces the
printed regressor, with one more, useless, input column).

Regressor columns are ordered lag-major: ``[y(t-1) (all channels), y(t-2), ...,
u(t-n_k) (all channels), u(t-n_k-1), ...]``. Everything here works in the standardised
units of :class:`Standardiser`.

A one-step training pair ``(phi(t), y(t))`` is used only when its target **and** all its
lagged outputs are training samples (:func:`pair_mask`): with the paper protocol's random
70 % mask a pair whose regressor contains a test output would leak the test set into
training. Inputs are the experimenter's and known at every sample, so lagged inputs are
not restricted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nlsysid.data import Trajectory
from nlsysid.identify.base import IdentificationError, diverged_like
from nlsysid.identify.constraints import Interval, Options, Sequence


@dataclass(frozen=True)
class Lags:
    """Output lags ``na``, input lags ``nb`` and input delay ``nk`` of a NARX regressor.

    ``keep`` (None: every column) selects the regressor columns a model with orders per
    channel uses, as indices into the regressor of ``(na, nb, nk)``
    (:mod:`nlsysid.identify.narx_orders`): :func:`regressors` returns only those.
    """

    na: int
    nb: int
    nk: int = 1
    keep: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        for name in ("na", "nb", "nk"):
            v = getattr(self, name)
            if not isinstance(v, int | np.integer) or isinstance(v, bool):
                raise IdentificationError(f"{name} must be an integer, got {v!r}")
        if self.na < 1:
            raise IdentificationError(f"na (output lags) must be >= 1, got {self.na}")
        if self.nb < 1:
            raise IdentificationError(f"nb (input lags) must be >= 1, got {self.nb}")
        if self.nk < 0:
            raise IdentificationError(f"nk (input delay) must be >= 0, got {self.nk}")

    @property
    def max_lag(self) -> int:
        """Samples the free run takes from the measurements (``n_warmup_``)."""
        return max(self.na, self.nk + self.nb - 1, 1)

    def n_regressors(self, n_outputs: int, n_inputs: int) -> int:
        if self.keep is not None:
            return len(self.keep)
        return self.na * n_outputs + self.nb * n_inputs


@dataclass(frozen=True)
class Standardiser:
    """Per-channel affine scaling ``(v - mean) / std`` of outputs and inputs.

    Fitted on the training samples only; a constant channel (a step with ``t_step = 0``)
    gets ``std = 1`` so that it maps to zero rather than to NaN.
    """

    y_mean: NDArray
    y_std: NDArray
    u_mean: NDArray
    u_std: NDArray

    @classmethod
    def fit(cls, y: NDArray, u: NDArray, mask: NDArray) -> Standardiser:
        ym, ys = y[mask].mean(axis=0), y[mask].std(axis=0)
        um, us = u[mask].mean(axis=0), u[mask].std(axis=0)
        # a channel that is constant (to round-off) carries no scale information
        ys = np.where(ys > 1e-12 * np.maximum(np.abs(ym), 1.0), ys, 1.0)
        us = np.where(us > 1e-12 * np.maximum(np.abs(um), 1.0), us, 1.0)
        return cls(ym, ys, um, us)

    def y(self, y: NDArray) -> NDArray:
        return (y - self.y_mean) / self.y_std

    def u(self, u: NDArray) -> NDArray:
        return (u - self.u_mean) / self.u_std

    def y_inverse(self, ys: NDArray) -> NDArray:
        return ys * self.y_std + self.y_mean


def output_regressors(y: NDArray, na: int) -> NDArray:
    """``(N, na*n_y)``: row ``t`` holds ``y(t-1), ..., y(t-na)``; rows ``t < na`` are NaN."""
    n, ny = y.shape
    out = np.full((n, na * ny), np.nan)
    for i in range(1, na + 1):
        out[i:, (i - 1) * ny : i * ny] = y[: n - i]
    return out


def input_regressors(u: NDArray, nb: int, nk: int) -> NDArray:
    """``(N, nb*n_u)``: row ``t`` holds ``u(t-nk), ..., u(t-nk-nb+1)``; early rows NaN."""
    n, nu = u.shape
    out = np.full((n, nb * nu), np.nan)
    for j in range(nb):
        d = nk + j
        if d < n:  # (a delay as long as the record leaves the column NaN)
            out[d:, j * nu : (j + 1) * nu] = u[: n - d]
    return out


def regressors(ys: NDArray, us: NDArray, lags: Lags, constant: bool = False) -> NDArray:
    """``[y(t-1..t-na), u(t-nk..t-nk-nb+1)]`` per row (only the columns ``lags.keep``
    where it is set; and a column of ones with ``constant``): the regressor matrix of
    one-step prediction."""
    parts = [output_regressors(ys, lags.na), input_regressors(us, lags.nb, lags.nk)]
    if lags.keep is not None:
        parts = [np.hstack(parts)[:, list(lags.keep)]]
    if constant:
        parts.append(np.ones((ys.shape[0], 1)))
    return np.hstack(parts)


def pair_mask(mask: NDArray, lags: Lags) -> NDArray:
    """Targets ``t`` usable for one-step training: ``t >= max_lag``, and ``y(t)`` and
    ``y(t-1), ..., y(t-na)`` are all training samples."""
    mask = np.asarray(mask, dtype=bool)
    ok = mask.copy()
    ok[: lags.max_lag] = False
    for i in range(1, lags.na + 1):
        ok[i:] &= mask[:-i]
    return ok


#: the constraints of the hyperparameters ARX and N3ARX share; lags may be whole floats
#: (``2.0`` from YAML is the lag 2, as :func:`~nlsysid.identify.structure.lag_candidates`
#: takes it)
NARX_CONSTRAINTS: dict[str, list[Any]] = {
    "na": [None, Interval("int", 1, None, whole_floats=True)],
    "nb": [None, Interval("int", 1, None, whole_floats=True)],
    "nk": [Interval("int", 0, None)],
    "lag_grid": [
        Sequence(Interval("int", 1, None, whole_floats=True), allow_empty=True)
    ],
    "val_fraction": [Interval("real", 0, 1, closed="left")],
    "val_split": [Options("random", "end")],
    "divergence_factor": [Interval("real", 0, None, closed="neither")],
}


def validation_split(
    mask: NDArray,
    val_fraction: float,
    how: str = "random",
    rng: np.random.Generator | None = None,
) -> tuple[NDArray, NDArray]:
    """Partition the training samples into a fitting set and a validation set.

    Parameters
    ----------
    mask : ndarray of bool (N,)
        Training samples.
    val_fraction : float
        Share of the training samples that validate (0: none).
    how : {"random", "end"}
        ``random``: a seeded random subset of the training samples, spread over the whole
        record (the records of the paper's plants are not stationary: start-up
        transients and PRBS regimes both have to be validated); ``end``: the last
        ``val_fraction`` of the training samples in time (a contiguous block: tests
        extrapolation in time).
    rng : numpy Generator
        Draws the random subset.

    Returns
    -------
    fit, val : ndarray of bool (N,)
        Disjoint; their union is ``mask``.
    """
    mask = np.asarray(mask, dtype=bool)
    idx = np.flatnonzero(mask)
    val = np.zeros_like(mask)
    if val_fraction > 0 and idx.size > 1:
        k = min(max(round(val_fraction * idx.size), 1), idx.size - 1)
        if how == "end":
            val[idx[idx.size - k :]] = True
        elif how == "random":
            if rng is None:
                raise IdentificationError("a random validation split needs a Generator")
            val[rng.choice(idx, size=k, replace=False)] = True
        else:
            raise IdentificationError(
                f"val_split must be 'random' or 'end', got {how!r}"
            )
    return mask & ~val, val


def check_trajectory(traj: Trajectory, who: str) -> float:
    """The uniform sample time of ``traj``; a NARX model needs one."""
    if traj.n_samples < 2 or not traj.is_uniform:
        raise IdentificationError(
            f"{who}: a NARX model needs a uniformly sampled trajectory "
            "(at least 2 samples, constant sample time)"
        )
    return traj.dt


def check_compatible(
    traj: Trajectory, who: str, n_inputs: int, n_outputs: int, dt: float
) -> None:
    """Raise if ``traj`` does not match the training channels or sample time."""
    if traj.n_inputs != n_inputs or traj.n_outputs != n_outputs:
        raise IdentificationError(
            f"{who}: trained on {n_inputs} input(s) and {n_outputs} output(s), the "
            f"trajectory has {traj.n_inputs} and {traj.n_outputs}"
        )
    if traj.n_samples > 1:
        dt_new = check_trajectory(traj, who)
        if abs(dt_new - dt) > 1e-6 * abs(dt):
            raise IdentificationError(
                f"{who}: trained with sample time {dt:g}, the trajectory has {dt_new:g} "
                "(a discrete-time model only runs at its own sample time)"
            )


def divergence_bounds(
    y: NDArray, mask: NDArray, factor: float
) -> tuple[NDArray, NDArray]:
    """Centre and half-width of the box a sane free run stays in.

    The half-width is ``factor`` times the training output range per channel (or the
    magnitude of the level where the range is zero), around the mid-range.
    """
    yt = y[mask]
    lo, hi = yt.min(axis=0), yt.max(axis=0)
    rng = hi - lo
    rng = np.where(rng > 0, rng, np.maximum(np.abs(hi), 1.0))
    return 0.5 * (lo + hi), factor * rng


def prepare_fit(
    model: Any, trajectory: Trajectory, mask: NDArray
) -> tuple[NDArray, NDArray]:
    """Set what every NARX fit learns first from its training record (sample time
    ``dt_``, channel counts, ``scaler_``, the divergence bound ``mid_``, ``half_``) on
    ``model``; return the record's outputs and inputs in standardised units."""
    model.dt_ = check_trajectory(trajectory, model.name)
    y, u = trajectory.y, trajectory.u
    model.n_inputs_, model.n_outputs_ = trajectory.n_inputs, trajectory.n_outputs
    model.scaler_ = Standardiser.fit(y, u, mask)
    model.mid_, model.half_ = divergence_bounds(y, mask, float(model.divergence_factor))
    return model.scaler_.y(y), model.scaler_.u(u)


def scaled_bound(model: Any) -> tuple[NDArray, NDArray]:
    """A fitted NARX model's divergence bound (``mid_``, ``half_``) in the standardised
    units its free run works in."""
    scaler = model.scaler_
    return (model.mid_ - scaler.y_mean) / scaler.y_std, model.half_ / scaler.y_std


def fitted_record(model: Any, trajectory: Trajectory) -> tuple[Lags, NDArray, NDArray]:
    """Check ``trajectory`` against the fitted ARX or N3ARX ``model``; return the model's
    lags and the record's outputs and inputs in its standardised units."""
    model._check_fitted()
    check_compatible(
        trajectory, model.name, model.n_inputs_, model.n_outputs_, model.dt_
    )
    # (a model pickled before orders per channel has no lags_)
    lags = getattr(model, "lags_", None) or Lags(model.na_, model.nb_, model.nk_)
    return lags, model.scaler_.y(trajectory.y), model.scaler_.u(trajectory.u)


def free_run(model: Any, trajectory: Trajectory, weights: Any) -> Trajectory:
    """The free run shared by ARX and N3ARX.

    Checks the record against the fitted model, runs the model's recursion
    ``model._run(weights, lags, ys, us)`` on standardised data from the first
    ``max_lag`` measured outputs, and maps the result back to physical units. A run that
    leaves the divergence bound comes back as a ``diverged`` result, not an error.
    """
    lags, ys, us = fitted_record(model, trajectory)
    if trajectory.n_samples <= lags.max_lag:
        y = trajectory.y.copy()
    else:
        with np.errstate(all="ignore"):
            yf, k_fail = model._run(weights, lags, ys, us)
        if k_fail is not None:
            return diverged_like(
                trajectory,
                model.n_outputs_,
                f"{model.name}: free run left {model.divergence_factor:g}x the training "
                f"output range (or became non-finite) at sample {k_fail} "
                f"(t = {trajectory.t[k_fail]:g})",
            )
        y = model.scaler_.y_inverse(yf)
    return Trajectory(
        t=trajectory.t,
        u=trajectory.u,
        y=y,
        name=model.name,
        meta={"status": "ok", "method": model.name, "n_warmup": model.n_warmup_},
    )
