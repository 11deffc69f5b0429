"""Shared fixtures: a small linear test plant with a closed-form response.

``FirstOrder`` registers itself as ``test_first_order`` (so every registry-wide test covers
it, as it would a user's new plant); keep this file small.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest
from numpy.typing import ArrayLike, NDArray

from nlsysid.data import Trajectory
from nlsysid.plants import KeyTerm, Plant, param


def first_order_state(x: NDArray, u: NDArray, plant: FirstOrder) -> NDArray:
    """Key term: the state itself (module level, so it pickles)."""
    return x[:, 0]


@dataclass(frozen=True, kw_only=True)
class FirstOrder(Plant):
    """``dx/dt = -a x + b u``, ``y = x``: the reference for zero-order-hold exactness."""

    name: ClassVar[str] = "test_first_order"
    state_names: ClassVar[tuple[str, ...]] = ("x",)
    state_units: ClassVar[tuple[str, ...]] = ("-",)
    input_names: ClassVar[tuple[str, ...]] = ("u",)
    input_units: ClassVar[tuple[str, ...]] = ("-",)
    output_states: ClassVar[tuple[int, ...]] = (0,)
    time_unit: ClassVar[str] = "s"
    key_terms: ClassVar[tuple[KeyTerm, ...]] = (KeyTerm("x", first_order_state),)
    greybox_params: ClassVar[tuple[str, ...]] = ("a",)

    a: float = param(
        0.8, unit="1/s", provenance="chosen", bounds=(0, math.inf), doc="decay rate"
    )
    b: float = param(1.5, unit="-/s", provenance="chosen", doc="input gain")

    x0: tuple[float, ...] = (0.0,)
    u_init: tuple[float, ...] = (0.0,)
    u_nom: tuple[float, ...] = (1.0,)
    prbs_range: tuple[float, float] = (-1.0, 1.0)
    u_bounds: tuple[float, float] = (-10.0, 10.0)
    dt: float = 0.1
    horizon: float = 20.0
    prbs_period: float = 0.7

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        return np.array([-self.a * x[0] + self.b * u[0]])

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        return np.array([[-self.a]]), np.array([[self.b]])

    def exact(self, t: NDArray, u: NDArray, x0: float) -> NDArray:
        """Closed-form response under zero-order hold: on ``[t_k, t_k+1)`` with ``u_k``,
        ``x(t) = x_k e^{-a (t - t_k)} + (b u_k / a)(1 - e^{-a (t - t_k)})``."""
        u = np.asarray(u, dtype=float).reshape(len(t), -1)[:, 0]
        x = np.empty(len(t))
        x[0] = x0
        for k in range(len(t) - 1):
            e = math.exp(-self.a * (t[k + 1] - t[k]))
            x[k + 1] = x[k] * e + self.b * u[k] / self.a * (1.0 - e)
        return x


@pytest.fixture
def first_order() -> FirstOrder:
    return FirstOrder()


@pytest.fixture(scope="session")
def migrated_db(tmp_path_factory):
    """An empty MLflow SQLite store with its schema migrated once (about 7 s); tests copy
    it instead of migrating a fresh store each time."""
    from mlflow.tracking import MlflowClient

    path = tmp_path_factory.getbasetemp() / "mlflow-template.db"
    if not path.exists():
        MlflowClient(f"sqlite:///{path}").search_experiments()
    return path


@pytest.fixture
def tracker(tmp_path, migrated_db):
    """A real MLflow tracker on a fresh SQLite store (a copy of the migrated template)."""
    import shutil

    from nlsysid.tracking import MLflowTracker

    shutil.copy(migrated_db, tmp_path / "mlflow.db")
    return MLflowTracker(
        f"sqlite:///{tmp_path / 'mlflow.db'}",
        "test",
        artifact_location=str(tmp_path / "art"),
    )


def _dead_time_record(nk: int, n: int = 400, seed: int = 0) -> Trajectory:
    u = np.random.default_rng(seed).uniform(-1.0, 1.0, n)
    y = np.zeros(n)
    for t in range(1, n):
        y[t] = 0.8 * y[t - 1] + (0.5 * u[t - nk] if t >= nk else 0.0)
    return Trajectory(t=np.arange(n, dtype=float), u=u, y=y)


@pytest.fixture(scope="session")
def dead_time_records() -> tuple[Trajectory, Trajectory]:
    """Training and test records of ``y(t) = 0.8 y(t-1) + 0.5 u(t-4)`` (a dead time of
    4 samples) under two random inputs, exactly."""
    return _dead_time_record(4), _dead_time_record(4, seed=1)
