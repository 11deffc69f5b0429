"""The realistic protocol in the engine: the holdout split of records measured at the
protocol's SNR (30 dB by default), scored against the noise-free output; the other
protocols' keys and numbers as before (quick horizons, ARX, no Δ0: seconds)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nlsysid.config import ConfigError, build, compose, job_key
from nlsysid.experiment import measurement_noise, noise_tag, prepare_data, run_one
from nlsysid.protocols import Holdout, Realistic, get


def cfg_of(*overrides: str):
    return compose(
        [
            "quick=true",
            "tracking=none",
            "canm=none",
            "plant=cstr",
            "method=arx",
            *overrides,
        ]
    )


def _snr_db(clean: np.ndarray, noisy: np.ndarray) -> float:
    """The measured SNR of one channel (the definition of add_measurement_noise)."""
    return float(20 * np.log10(np.std(clean) / np.std(noisy - clean)))


def test_realistic_is_a_holdout_with_its_own_snr():
    p = get("realistic")
    assert isinstance(p, Holdout) and p.name == "realistic"
    assert p.snr_db == 30.0 and p.needs_fresh and p.train_fraction == 1.0
    assert Realistic(snr_db=10).snr_db == 10
    with pytest.raises(ValueError, match="snr_db"):
        Realistic(snr_db=math.inf)


@pytest.mark.parametrize("snr", [30.0, 20.0])
def test_a_realistic_job_measures_noisy_records_and_scores_the_clean_truth(snr):
    extra = [] if snr == 30.0 else [f"protocol.snr_db={snr:g}"]
    c = build(cfg_of("protocol=realistic", "excitation=prbs", *extra))
    d = prepare_data(c)
    assert d.split.protocol == "realistic"
    # both measured records are noisy at the asked SNR (within sampling error: the
    # noise std of a few hundred samples is off by a few %, i.e. a fraction of a dB)
    assert _snr_db(d.clean.y[:, 0], d.split.train.y[:, 0]) == pytest.approx(snr, abs=1)
    assert _snr_db(d.fresh_clean.y[:, 0], d.split.test.y[:, 0]) == pytest.approx(
        snr, abs=1
    )
    # the truth the test is scored on is the clean fresh record
    assert d.truth_test is d.fresh_clean
    assert not np.array_equal(d.split.test.y, d.truth_test.y)
    assert noise_tag(measurement_noise(c)) == f"{snr:g}"


def test_realistic_at_30_db_sees_the_data_of_holdout_with_snr30():
    r = prepare_data(build(cfg_of("protocol=realistic", "excitation=prbs")))
    h = prepare_data(
        build(cfg_of("protocol=holdout", "noise=snr30", "excitation=prbs"))
    )
    for side in ("train", "test"):
        np.testing.assert_array_equal(
            getattr(r.split, side).y, getattr(h.split, side).y
        )
    np.testing.assert_array_equal(r.truth_test.y, h.truth_test.y)


def test_a_noise_group_at_another_snr_is_a_config_error():
    with pytest.raises(ConfigError, match=r"noise\.snr_db: protocol realistic .*30"):
        run_one(cfg_of("protocol=realistic", "noise=snr20"))
    # caught when the config is built, so a sweep refuses it before its first job
    with pytest.raises(ConfigError, match=r"noise\.snr_db: protocol realistic .*30"):
        build(cfg_of("protocol=realistic", "noise=snr20"))
    # the same SNR twice says one thing: allowed
    c = build(cfg_of("protocol=realistic", "noise=snr30"))
    assert noise_tag(measurement_noise(c)) == "30"


#: (overrides, job key, test RMSE, train RMSE) of paper and holdout jobs computed by the
#: code before the realistic protocol existed: they must not move
BEFORE = [
    (
        ["protocol=holdout", "noise=snr30", "excitation=prbs"],
        "85e2288ac0161a93",
        3.804312620246507,
        2.2255972315921215,
    ),
    (
        ["protocol=paper", "excitation=step"],
        "62fda2fb99f66f6e",
        0.003178541675039723,
        0.002818269212182269,
    ),
    (["protocol=holdout"], "5b8545e52744ae63", 0.5047539800672092, 0.3174854388292612),
]


@pytest.mark.filterwarnings("ignore:.*excitation order 0")
@pytest.mark.parametrize(("overrides", "key", "test", "train"), BEFORE)
def test_paper_and_holdout_jobs_keep_their_keys_and_numbers(
    overrides, key, test, train
):
    cfg = cfg_of(*overrides)
    assert job_key(cfg) == key
    m = run_one(cfg)
    assert (m["test/rmse"], m["train/rmse"]) == (test, train)
    assert noise_tag(measurement_noise(build(cfg))) == (
        "30" if "noise=snr30" in overrides else "none"
    )
