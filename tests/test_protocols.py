"""Split fractions of the protocols (paper Eqs. 29-31; design.md "How data flows").

The sample counts are written out (``round(0.7 N)`` train, the rest test) and checked on
the masks; the paper protocol's draw is pinned to the ``split`` seed stream.
"""

from __future__ import annotations

import numpy as np
import pytest

from nlsysid import Step, plants, protocols
from nlsysid.data import Trajectory
from nlsysid.protocols import Chronological, Holdout, PaperSplit, Realistic


def _record(n: int, level: float = 0.0) -> Trajectory:
    t = np.arange(n) * 0.5
    return Trajectory(t=t, u=level + np.sin(t)[:, None], y=np.cos(t)[:, None])


# (N, train count round(0.7 N), test count N - round(0.7 N))
COUNTS = [(10, 7, 3), (201, 141, 60), (1000, 700, 300), (1001, 701, 300), (3, 2, 1)]


@pytest.mark.parametrize(("n", "n_train", "n_test"), COUNTS)
def test_paper_split_is_a_random_70_30_partition(n, n_train, n_test):
    data = _record(n)
    s = PaperSplit().split(data, None, np.random.default_rng(5))
    assert s.train is data and s.test is data
    assert s.train_mask.sum() == n_train
    assert s.test_mask.sum() == n_test
    assert not np.any(s.train_mask & s.test_mask)  # disjoint
    assert np.all(s.train_mask | s.test_mask)  # covering
    assert s.protocol == "paper"


def test_paper_split_draws_from_the_given_generator():
    """One permutation of the samples: its first 70 % train (the stream a job's ``split``
    seed gives); another seed, another draw."""
    n = 1000
    s = PaperSplit().split(_record(n), None, np.random.default_rng(11))
    perm = np.random.default_rng(11).permutation(n)
    assert set(np.flatnonzero(s.train_mask)) == set(perm[:700])
    # random, not a block: training samples in every tenth of the record
    assert all(s.train_mask[k : k + 100].any() for k in range(0, n, 100))
    assert not s.train_mask[:700].all()
    other = PaperSplit().split(_record(n), None, np.random.default_rng(12))
    assert not np.array_equal(other.train_mask, s.train_mask)


@pytest.mark.parametrize("fraction", [0.1, 0.3, 0.5])
def test_paper_split_with_less_training_data_keeps_the_same_test_share(fraction):
    n = 1000
    s = PaperSplit(train_fraction=fraction).split(
        _record(n), None, np.random.default_rng(2)
    )
    assert s.train_mask.sum() == round(fraction * n)
    assert s.test_mask.sum() == 300
    assert not np.any(s.train_mask & s.test_mask)
    full = PaperSplit().split(_record(n), None, np.random.default_rng(2))
    np.testing.assert_array_equal(s.test_mask, full.test_mask)  # same test samples


def test_paper_split_of_the_whole_record_scores_it_all():
    s = PaperSplit(train_fraction=1.0).split(
        _record(50), None, np.random.default_rng(0)
    )
    assert s.train_mask.all() and s.test_mask.all()


@pytest.mark.parametrize(("n", "n_train", "n_test"), COUNTS)
def test_chronological_split_is_first_70_last_30(n, n_train, n_test):
    data = _record(n)
    s = Chronological().split(data, None, np.random.default_rng(0))
    expected_train = np.arange(n) < n_train
    np.testing.assert_array_equal(s.train_mask, expected_train)
    np.testing.assert_array_equal(s.test_mask, ~expected_train)
    assert s.test_mask.sum() == n_test
    assert s.train is data and s.test is data


def test_chronological_split_draws_nothing():
    g = np.random.default_rng(0)
    state = g.bit_generator.state
    Chronological().split(_record(100), None, g)
    assert g.bit_generator.state == state


def test_chronological_with_less_training_data_tests_the_same_tail():
    s = Chronological(train_fraction=0.4).split(_record(100), None, None)
    np.testing.assert_array_equal(s.train_mask, np.arange(100) < 40)
    np.testing.assert_array_equal(s.test_mask, np.arange(100) >= 70)


def test_holdout_trains_on_one_record_and_tests_all_of_the_fresh_one():
    data, fresh = _record(200), _record(150, level=0.3)
    s = Holdout().split(data, fresh, None)
    assert s.train is data and s.test is fresh
    assert s.train_mask.all() and s.test_mask.shape == (150,) and s.test_mask.all()
    part = Holdout(train_fraction=0.25).split(data, fresh, None)
    np.testing.assert_array_equal(part.train_mask, np.arange(200) < 50)
    with pytest.raises(ValueError, match="fresh"):
        Holdout().split(data, None, None)


def test_realistic_splits_as_the_holdout_does():
    """The realistic protocol only adds its SNR (the engine applies the noise): its
    split of a pair of records is the holdout's, under its own name."""
    data, fresh = _record(200), _record(150, level=0.3)
    r = Realistic(train_fraction=0.5).split(data, fresh, None)
    h = Holdout(train_fraction=0.5).split(data, fresh, None)
    assert r.protocol == "realistic" and h.protocol == "holdout"
    assert r.train is data and r.test is fresh
    np.testing.assert_array_equal(r.train_mask, h.train_mask)
    np.testing.assert_array_equal(r.test_mask, h.test_mask)
    assert type(protocols.get("realistic", snr_db=20.0)) is Realistic
    with pytest.raises(ValueError, match="realistic needs a fresh"):
        Realistic().split(data, None, None)


def test_protocol_registry_and_fractions():
    assert protocols.get("paper").train_fraction == 0.7
    assert protocols.get("chronological").train_fraction == 0.7
    assert protocols.get("holdout").train_fraction == 1.0
    assert type(protocols.get("holdout", train_fraction=0.5)) is Holdout
    for bad in (0.0, -0.1, 1.5):
        with pytest.raises(ValueError, match="train_fraction"):
            PaperSplit(train_fraction=bad)
    with pytest.raises(KeyError, match="unknown protocol"):
        protocols.get("kfold")


# ---------------------------------------------------------------------------- through a job


def _job(*overrides: str):
    from nlsysid.config import build, compose
    from nlsysid.experiment import prepare_data

    c = build(compose(["quick=true", "tracking=none", "method=arx", *overrides]))
    return c, prepare_data(c)


def test_a_job_splits_its_record_70_30_on_the_split_stream():
    from nlsysid.experiment import seed_streams

    _, d = _job("protocol=paper", "seed=3")
    n = d.clean.n_samples
    assert d.split.train_mask.sum() == round(0.7 * n)
    assert d.split.test_mask.sum() == n - round(0.7 * n)
    perm = np.random.default_rng(seed_streams(3)["split"]).permutation(n)
    assert set(np.flatnonzero(d.split.train_mask)) == set(perm[: round(0.7 * n)])


def test_a_holdout_job_tests_on_a_fresh_input_to_the_same_plant():
    from nlsysid.simulate import simulate

    for excitation in ("prbs", "step"):
        c, d = _job("protocol=holdout", f"excitation={excitation}")
        train, test = d.split.train, d.split.test
        assert not np.array_equal(test.u, train.u)  # another realisation
        np.testing.assert_array_equal(test.t, train.t)
        # the same plant: its own simulation of the fresh input is the test record
        again = simulate(c.plant, test.t, test.u, c.plant.x0)
        np.testing.assert_allclose(again.y, test.y, rtol=1e-6, atol=1e-9)
        np.testing.assert_array_equal(d.truth_test.y, test.y)  # no noise configured
        if excitation == "step":
            lo, hi = c.plant.prbs_range
            level = float(test.u[-1, 0])
            assert lo <= level <= hi
            assert abs(level - float(train.u[-1, 0])) >= 0.25 * (hi - lo)


def test_a_fresh_mimo_step_draws_a_level_per_stepping_input():
    from nlsysid.protocols import fresh_excitation
    from tests.mimo_plants import ToyMIMO

    toy = ToyMIMO(prbs_range=((0.0, 1.0), (2.0, 4.0)))
    for seed in range(5):
        step = Step(t_step_fraction=0.25)
        fresh = fresh_excitation(step, toy, np.random.default_rng(seed))
        assert fresh.t_step_fraction == 0.25 and len(fresh.u_final) == 2
        for j in range(2):
            lo, hi = toy.prbs_range_of(j)
            level = fresh.levels_of(toy, j)[1]
            assert lo <= level <= hi
            assert abs(level - step.levels_of(toy, j)[1]) >= 0.25 * (hi - lo)
        # input 0 draws first, exactly as the one-input rule draws it
        siso = plants.get(
            "test_first_order", prbs_range=(0.0, 1.0), u_init=(0.5,), u_nom=(0.7,)
        )
        first = fresh_excitation(step, siso, np.random.default_rng(seed))
        assert fresh.u_final[0] == first.u_final
    held = fresh_excitation(Step(inputs=[1]), toy, np.random.default_rng(0))
    assert held.levels_of(toy, 0) == (toy.u_init[0], toy.u_init[0])  # still held
