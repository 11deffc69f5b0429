"""The standardised training record of an N3ARX fit and its validation score."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from nlsysid.identify.n3arx.network import free_run
from nlsysid.identify.narx_data import Lags
from nlsysid.identify.structure import validation_rmse

#: validation score of a free run that diverged (standardised RMSEs are far below it)
DIVERGED = 1e9


@dataclass(frozen=True)
class FitData:
    """Standardised training record, its sample sets (fitting / validation) and the
    free run's bound and form."""

    ys: NDArray
    us: NDArray
    mask: NDArray
    fit: NDArray
    val: NDArray
    end: int  # one past the last training sample: the validation free run stops there
    mid: NDArray  # the divergence bound |y - mid| < half, standardised
    half: NDArray
    increment: bool

    def run(
        self, weights: dict[str, NDArray], lags: Lags, ys: NDArray, us: NDArray
    ) -> tuple[NDArray, int | None]:
        """:func:`~nlsysid.identify.n3arx.network.free_run` within this fit's bound."""
        return free_run(weights, lags, ys, us, self.mid, self.half, self.increment)


def val_free_run(weights: dict[str, NDArray], lags: Lags, data: FitData) -> float:
    """Standardised free-run RMSE (mean over channels) at the validation samples.

    The run starts at the record's first sample, as the test free run does, and runs to
    the last training sample. A run that diverges scores :data:`DIVERGED` plus the share
    of the record it did not reach.
    """
    rmse, k_fail = validation_rmse(
        lambda ys, us: data.run(weights, lags, ys, us),
        data.ys,
        data.us,
        data.val,
        data.end,
        lags.max_lag,
    )
    if k_fail is not None:
        # ranked after every run that survives; among diverged runs, later is better
        # (so that early stopping and fine-tuning can climb out of an unstable start)
        return DIVERGED + (data.end - k_fail) / data.end
    return np.inf if rmse is None else float(rmse.mean())
