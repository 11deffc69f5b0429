"""The estimator contract every registered method keeps (design.md §5; scikit-learn's
``check_estimator`` in small): parameters that clone and round-trip, a ``fit`` that
returns the estimator, an unfitted model that refuses to simulate, a fitted one that
pickles, and every ``__init__`` argument declared in ``_parameter_constraints`` with each
declaration enforced by ``check_params``.

One tiny fit per method (a short heat-exchanger record, small epochs and grids, a given
threshold), so the contract costs seconds, not the methods' own test files' minutes.
"""

from __future__ import annotations

import inspect
import math
import pickle
from typing import Any

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.exceptions import NotFittedError

import nlsysid
from nlsysid import methods, protocols
from nlsysid.identify.base import IdentificationError, Identifier
from nlsysid.identify.constraints import NO_VALIDATION, Interval, satisfies
from nlsysid.signals import PRBS
from nlsysid.simulate import simulate_excitation

#: small, fast settings per method (a method registered later runs its defaults)
FAST: dict[str, dict[str, Any]] = {
    "arx": {"na": 1, "nb": 1},
    "ksindyc": {"threshold": 0.1},
    "n3arx": {"na": 1, "nb": 1, "width": 4, "epochs": 2, "random_state": 0},
    # a tuple and a dict among the settings: clone and set_params must carry them
    "nl2sq": {
        "params": ("UA",),
        "initial_guess": {"UA": 9.0},
        "n_starts": 2,
        "max_nfev": 3,
        "random_state": 0,
    },
    "sindyc": {"threshold": 0.1},
}

NAMES = methods.names()


@pytest.fixture(scope="module")
def split() -> protocols.Split:
    plant = nlsysid.plants.get("heat_exchanger")
    rng = np.random.default_rng(0)
    data = simulate_excitation(plant, PRBS(), rng=rng, rtol=1e-10, horizon=30.0, dt=0.2)
    return protocols.get("paper").split(data, None, rng)


def make(name: str, **extra: Any) -> Identifier:
    plant = nlsysid.plants.get("heat_exchanger")
    return methods.get(name, plant=plant, **{**FAST.get(name, {}), **extra})


_fitted: dict[str, tuple[Identifier, Identifier]] = {}


def fitted(name: str, split: protocols.Split) -> tuple[Identifier, Identifier]:
    """``(estimator, what fit returned)``, fitted once per method."""
    if name not in _fitted:
        est = make(name)
        _fitted[name] = (est, est.fit(split.train, split.train_mask))
    return _fitted[name]


# --------------------------------------------------------------------------- params


@pytest.mark.parametrize("name", NAMES)
def test_clone_gives_equal_parameters(name):
    est = make(name)
    twin = clone(est)
    assert twin is not est and type(twin) is type(est)
    assert twin.get_params(deep=False) == est.get_params(deep=False)


@pytest.mark.parametrize("name", NAMES)
def test_get_params_set_params_round_trip(name):
    est = make(name)
    params = est.get_params(deep=False)
    fresh = methods.get(name)
    assert fresh.set_params(**params) is fresh
    assert fresh.get_params(deep=False) == params
    fresh.check_params()


# --------------------------------------------------------------------------- fit


@pytest.mark.parametrize("name", NAMES)
def test_unfitted_simulate_raises_not_fitted(name, split):
    with pytest.raises(NotFittedError):
        make(name).simulate(split.test)


@pytest.mark.parametrize("name", NAMES)
def test_fit_returns_self(name, split):
    est, returned = fitted(name, split)
    assert returned is est
    assert est.n_train_ == int(split.train_mask.sum())


@pytest.mark.parametrize("name", NAMES)
def test_pickle_round_trip_simulates_the_same(name, split):
    est, _ = fitted(name, split)
    again = pickle.loads(pickle.dumps(est))
    a, b = est.simulate(split.test), again.simulate(split.test)
    assert a.meta["status"] == b.meta["status"]
    np.testing.assert_array_equal(a.y, b.y)


# --------------------------------------------------------------------------- constraints


@pytest.mark.parametrize("name", NAMES)
def test_every_init_argument_is_declared(name):
    cls = methods.get_class(name)
    args = [
        p.name
        for p in inspect.signature(cls.__init__).parameters.values()
        if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    ]
    assert sorted(cls._parameter_constraints) == sorted(args)


class _Nonsense:
    """No constraint but ``NO_VALIDATION`` accepts it."""

    def __repr__(self) -> str:
        return "<nonsense>"


def invalid_values(constraints: list[Any]) -> list[Any]:
    """Values ``constraints`` reject: generic nonsense, and each interval's near misses."""
    candidates: list[Any] = [
        _Nonsense(),
        "no-such-option",
        -1,
        1.5,
        math.nan,
        math.inf,
        True,
        [],
        [_Nonsense()],
    ]
    for c in constraints:
        if isinstance(c, Interval):
            for edge, step in ((c.low, -1), (c.high, 1)):
                if edge is not None:
                    candidates += [edge, edge + step, edge + 0.5 * step]
    return [v for v in candidates if not satisfies(v, constraints)]


@pytest.mark.parametrize("name", NAMES)
def test_each_declared_constraint_is_enforced(name):
    make(name).check_params()  # the settings the cases start from are valid
    cls = methods.get_class(name)
    for key, allowed in cls._parameter_constraints.items():
        if allowed == NO_VALIDATION:
            continue
        bad = invalid_values(allowed)
        assert bad, key
        for value in bad:
            est = make(name).set_params(**{key: value})
            with pytest.raises(IdentificationError) as err:
                est.check_params()
            assert str(err.value).startswith(f"{name}: {key} "), (key, value)
