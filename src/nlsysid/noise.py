"""Additive Gaussian measurement noise at a given SNR (dB), seeded."""

from __future__ import annotations

import numpy as np

from nlsysid.data import Trajectory


def add_measurement_noise(
    trajectory: Trajectory, snr_db: float | None, rng: np.random.Generator
) -> Trajectory:
    """Noisy copy of ``trajectory``: measured channels (``y`` and ``x``) get white noise.

    Per channel, the noise standard deviation is ``std(signal) / 10**(snr_db / 20)``
    (SNR as a power ratio of the signal's variation to the noise). ``snr_db=None`` returns
    the trajectory unchanged. Inputs are not corrupted (they are set, not measured). The
    output is the noisy state where the output is a state, so ``y`` and ``x`` agree.
    """
    if snr_db is None:
        return trajectory
    if not np.isfinite(snr_db):
        raise ValueError(f"noise: snr_db must be finite, got {snr_db}")
    scale = 10.0 ** (-snr_db / 20.0)
    meta = {**trajectory.meta, "snr_db": float(snr_db)}
    if trajectory.x is not None:
        sd = np.std(trajectory.x, axis=0) * scale
        x = trajectory.x + rng.normal(size=trajectory.x.shape) * sd
        # outputs that are states stay consistent with the noisy states
        y = trajectory.y.copy()
        for j in range(y.shape[1]):
            hits = np.flatnonzero(np.all(trajectory.x == trajectory.y[:, [j]], axis=0))
            y[:, j] = (
                x[:, hits[0]]
                if hits.size
                else (
                    trajectory.y[:, j]
                    + rng.normal(size=y.shape[0]) * np.std(y[:, j]) * scale
                )
            )
        return trajectory.with_(x=x, y=y, meta=meta)
    sd = np.std(trajectory.y, axis=0) * scale
    return trajectory.with_(
        y=trajectory.y + rng.normal(size=trajectory.y.shape) * sd, meta=meta
    )
