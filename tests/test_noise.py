"""The SNR that :func:`nlsysid.noise.add_measurement_noise` actually produces.

SNR here is measured, not read back: ``10 log10(var(clean) / var(noisy - clean))`` per
channel over a long record, against the requested dB. With N samples the noise variance
is estimated to a relative standard error of sqrt(2 / N) (0.01 dB at N = 2e5).
"""

from __future__ import annotations

import numpy as np
import pytest

from nlsysid.data import Trajectory
from nlsysid.noise import add_measurement_noise

N = 200_000
TOL_DB = 0.05


def measured_snr_db(clean: np.ndarray, noisy: np.ndarray) -> np.ndarray:
    return 10.0 * np.log10(np.var(clean, axis=0) / np.var(noisy - clean, axis=0))


def _record(with_states: bool) -> Trajectory:
    """Three channels of very different levels and spreads (a temperature near 440, a
    level near 0.01, a signed signal), and an input."""
    t = np.arange(N) * 0.01
    rng = np.random.default_rng(123)
    u = np.where(np.sin(0.05 * t) > 0, 1.0, 0.2)[:, None]
    sig = np.column_stack(
        [
            440.0 + 3.0 * np.sin(0.3 * t) + rng.normal(size=N) * 0.5,
            0.01 + 0.002 * np.cos(0.07 * t),
            np.sin(1.3 * t) * np.exp(-1e-5 * t),
        ]
    )
    if with_states:
        # outputs: the third state, and a channel that is no state
        y = np.column_stack([sig[:, 2], 2.0 * sig[:, 0] - 5.0])
        return Trajectory(t=t, u=u, y=y, x=sig)
    return Trajectory(t=t, u=u, y=sig)


@pytest.mark.parametrize("snr_db", [0.0, 10.0, 20.0, 40.0])
def test_measured_snr_of_every_output_channel(snr_db):
    clean = _record(with_states=False)
    noisy = add_measurement_noise(clean, snr_db, np.random.default_rng(7))
    np.testing.assert_allclose(measured_snr_db(clean.y, noisy.y), snr_db, atol=TOL_DB)
    np.testing.assert_array_equal(noisy.u, clean.u)  # inputs are set, not measured
    assert noisy.meta["snr_db"] == snr_db


@pytest.mark.parametrize("snr_db", [15.0, 30.0])
def test_measured_snr_of_states_and_outputs(snr_db):
    clean = _record(with_states=True)
    noisy = add_measurement_noise(clean, snr_db, np.random.default_rng(8))
    np.testing.assert_allclose(measured_snr_db(clean.x, noisy.x), snr_db, atol=TOL_DB)
    np.testing.assert_allclose(measured_snr_db(clean.y, noisy.y), snr_db, atol=TOL_DB)
    # an output that is a state is that noisy state, not a second draw
    np.testing.assert_array_equal(noisy.y[:, 0], noisy.x[:, 2])
    np.testing.assert_array_equal(noisy.u, clean.u)


def test_the_noise_is_white_zero_mean_and_gaussian():
    clean = _record(with_states=False)
    noisy = add_measurement_noise(clean, 20.0, np.random.default_rng(9))
    e = (noisy.y - clean.y) / np.std(noisy.y - clean.y, axis=0)
    assert np.all(np.abs(e.mean(axis=0)) < 5.0 / np.sqrt(N))
    lag1 = np.mean(e[1:] * e[:-1], axis=0)
    assert np.all(np.abs(lag1) < 5.0 / np.sqrt(N))
    assert np.all(np.abs(np.mean(e**4, axis=0) - 3.0) < 0.1)  # kurtosis of a normal
    # independent channels
    c = np.corrcoef(e.T)
    assert np.all(np.abs(c[np.triu_indices(3, 1)]) < 5.0 / np.sqrt(N))


def test_no_noise_leaves_the_data_unchanged():
    clean = _record(with_states=True)
    g = np.random.default_rng(0)
    state = g.bit_generator.state
    assert add_measurement_noise(clean, None, g) is clean
    assert g.bit_generator.state == state  # draws nothing


def test_noise_is_reproducible_from_the_seed():
    clean = _record(with_states=True)
    a = add_measurement_noise(clean, 20.0, np.random.default_rng(42))
    b = add_measurement_noise(clean, 20.0, np.random.default_rng(42))
    c = add_measurement_noise(clean, 20.0, np.random.default_rng(43))
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.y, b.y)
    assert not np.array_equal(a.x, c.x)


@pytest.mark.parametrize("bad", [np.inf, -np.inf, np.nan])
def test_non_finite_snr_is_rejected(bad):
    with pytest.raises(ValueError, match="snr_db must be finite"):
        add_measurement_noise(_record(False), bad, np.random.default_rng(0))


def test_the_experiment_records_carry_the_configured_snr():
    """``noise=snr20`` through the config: the measured training record is 20 dB above
    its noise (a short record: a looser tolerance), the score's truth is noise-free."""
    from nlsysid.config import build, compose
    from nlsysid.experiment import prepare_data

    d = prepare_data(
        build(compose(["quick=true", "tracking=none", "method=arx", "noise=snr20"]))
    )
    n = d.clean.n_samples
    snr = measured_snr_db(d.clean.y, d.split.train.y)
    np.testing.assert_allclose(snr, 20.0, atol=5 * 10 * np.log10(1 + np.sqrt(2 / n)))
    np.testing.assert_array_equal(d.truth_test.y, d.clean.y)
