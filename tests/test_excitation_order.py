"""Order of persistent excitation (``nlsysid.excitation_order``) and the fit warning."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import nlsysid.plants
from nlsysid.data import Trajectory
from nlsysid.excitation_order import ExcitationWarning, excitation_order
from nlsysid.identify.arx import ARX
from nlsysid.identify.nl2sq import NL2SQ
from nlsysid.signals import PRBS, Step
from nlsysid.simulate import simulate_excitation


def test_orders_of_known_signals() -> None:
    n = 600
    t = np.arange(n)
    assert excitation_order(np.full(n, 102.0)).tolist() == [0]
    # a sinusoid over whole periods spans sin and cos: order 2
    assert excitation_order(np.sin(2 * np.pi * t / 20)).tolist() == [2]
    # two sinusoids: 4; white noise: every order tested
    two = np.sin(2 * np.pi * t / 20) + np.sin(2 * np.pi * t / 30)
    assert excitation_order(two).tolist() == [4]
    rng = np.random.default_rng(0)
    assert excitation_order(rng.normal(size=(n, 2)), max_order=12).tolist() == [12, 12]
    # channels are judged one by one: a constant next to an exciting one
    mixed = np.column_stack([np.ones(n), rng.normal(size=n)])
    assert excitation_order(mixed, max_order=5).tolist() == [0, 5]
    # default order cap: min(N // 3, 50), as MATLAB's pexcit
    assert excitation_order(rng.normal(size=30)).tolist() == [10]


def test_short_records() -> None:
    # two differing samples vary; one sample cannot
    assert excitation_order(np.array([0.0, 1.0])).tolist() == [1]
    assert excitation_order(np.array([3.0])).tolist() == [0]
    # the largest order a record allows: (N + 1) // 2 lags
    assert excitation_order(np.random.default_rng(1).normal(size=11), 6).tolist() == [6]


def test_constant_to_round_off_is_order_zero() -> None:
    u = np.full(500, 0.1) + np.where(np.arange(500) % 2, 1e-17, 0.0)
    assert excitation_order(u).tolist() == [0]


@pytest.mark.parametrize(
    ("u", "kw", "field"),
    [
        (np.ones((10, 2, 2)), {}, "shape"),
        (np.array([1.0, np.nan, 2.0]), {}, "NaN"),
        (np.ones(30), {"max_order": 0}, "max_order"),
        (np.ones(30), {"max_order": 2.5}, "max_order"),
        (np.ones(30), {"max_order": True}, "max_order"),
        (np.ones(10), {"max_order": 6}, "max_order = 6 needs at least 11 samples"),
        (np.ones(30), {"threshold": 0.0}, "threshold"),
    ],
)
def test_bad_input_names_the_field(u: np.ndarray, kw: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        excitation_order(u, **kw)


def test_step_record_warns_black_box_not_grey_box() -> None:
    # the paper's step records apply the step at the first sample: a constant input
    plant = nlsysid.plants.get("heat_exchanger")
    step = simulate_excitation(plant, Step(), rng=np.random.default_rng(0))
    with pytest.warns(ExcitationWarning, match="u0 is constant"):
        arx = ARX(na=1, nb=1).fit(step)
    assert arx.excitation_order_.tolist() == [0]
    with warnings.catch_warnings():
        warnings.simplefilter("error", ExcitationWarning)
        grey = NL2SQ(plant, random_state=0, max_nfev=2).fit(step)
    assert grey.excitation_order_.tolist() == [0]

    prbs = simulate_excitation(plant, PRBS(), rng=np.random.default_rng(0))
    with warnings.catch_warnings():
        warnings.simplefilter("error", ExcitationWarning)
        arx = ARX(na=1, nb=1).fit(prbs)
    assert arx.excitation_order_[0] >= 10


def test_step_inside_the_record_is_exciting() -> None:
    n = 300
    u = np.where(np.arange(n) < 100, 0.0, 1.0)[:, None]
    y = np.cumsum(u, axis=0) * 0.01
    traj = Trajectory(t=np.arange(n, dtype=float), u=u, y=y)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ExcitationWarning)
        arx = ARX(na=1, nb=1).fit(traj)
    assert arx.excitation_order_[0] > 0
