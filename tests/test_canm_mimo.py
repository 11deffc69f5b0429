"""CANM Δ0 of MIMO plants: one value and class per input-output pair (issue 24)."""

from __future__ import annotations

import math
import types
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pandas as pd
import pytest
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import block_diag

from nlsysid import canm, experiment, plants
from nlsysid.cli import canm as cli
from nlsysid.plants import REGISTRY, Plant
from nlsysid.signals import PRBS, Step
from nlsysid.simulate import time_grid
from tests.mimo_plants import ToyMIMO

# ---------------------------------------------------------------------------- a decoupled 2x2


def _decoupled(a: Plant, b: Plant) -> Plant:
    """The 2x2 plant made of the SISO plants ``a`` (input 1 -> output 1) and ``b``
    (input 2 -> output 2), side by side without coupling, on ``a``'s grid."""
    na = a.n_states

    @dataclass(frozen=True, kw_only=True)
    class Decoupled(Plant):
        name: ClassVar[str] = f"decoupled_{a.name}_{b.name}"
        state_names: ClassVar[tuple[str, ...]] = tuple(
            f"{s}_a" for s in a.state_names
        ) + tuple(f"{s}_b" for s in b.state_names)
        state_units: ClassVar[tuple[str, ...]] = a.state_units + b.state_units
        input_names: ClassVar[tuple[str, ...]] = ("u_a", "u_b")
        input_units: ClassVar[tuple[str, ...]] = a.input_units + b.input_units
        output_states: ClassVar[tuple[int, ...]] = (
            a.output_states[0],
            na + b.output_states[0],
        )
        time_unit: ClassVar[str] = a.time_unit
        state_scale: ClassVar[tuple[float, ...]] = tuple(a.scale) + tuple(b.scale)

        x0: tuple[float, ...] = tuple(a.x0) + tuple(b.x0)
        u_init: tuple[float, ...] = (a.u_init[0], b.u_init[0])
        u_nom: tuple[float, ...] = (a.u_nom[0], b.u_nom[0])
        dt: float = a.dt
        horizon: float = a.horizon

        def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
            return np.concatenate([a.rhs(t, x[:na], u[:1]), b.rhs(t, x[na:], u[1:])])

        def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
            x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
            ja, ba = a.jacobian(x[:na], u[:1])
            jb, bb = b.jacobian(x[na:], u[1:])
            return block_diag(ja, jb), block_diag(ba, bb)

    REGISTRY.pop(Decoupled.name, None)  # a test plant, not a registered one
    return Decoupled()


def _pairs():
    bio = plants.get("bioreactor")
    he = plants.get("heat_exchanger")
    return {
        # the brief's case: two copies of one plant (the second with a smaller step)
        "bio+bio": (bio, bio.replace(u_nom=(0.29,))),
        # different classes per pair: the heat exchanger (medium) beside the bioreactor
        # (mild), both on the heat exchanger's grid
        "he+bio": (he, bio.replace(dt=he.dt, horizon=he.horizon)),
    }


@pytest.mark.parametrize("which", ["bio+bio", "he+bio"])
def test_decoupled_plant_gives_the_siso_delta0_on_the_diagonal(which):
    a, b = _pairs()[which]
    m = canm.delta0(_decoupled(a, b), Step())
    assert isinstance(m, canm.CANMMatrix) and m.shape == (2, 2)
    for k, siso in enumerate((a, b)):
        ref = canm.delta0(siso, Step())
        assert m.pairs[k, k] == pytest.approx(ref.delta0, rel=1e-6)
        assert m.t_f_pairs[k, k] == pytest.approx(ref.t_f, rel=1e-6)
        assert m.levels[k][k] == ref.level and m.cases[k][k] == ref.case
        np.testing.assert_allclose(m.results[k][k].y_true, ref.y_true, rtol=1e-7)
    # input a cannot reach output b (and b not a): no Δ0, a declared case
    for i, j in ((0, 1), (1, 0)):
        assert math.isnan(m.pairs[i, j]) and math.isnan(m.t_f_pairs[i, j])
        assert m.levels[i][j] == m.cases[i][j] == canm.NO_RESPONSE
        assert m.results[i][j] is None
    assert m.n_responding == 2
    # the aggregate is the maximum over the responding pairs, classed by Eq. 8
    k = int(np.argmax(np.diag(m.pairs)))
    assert m.delta0 == m.pairs[k, k] == np.nanmax(m.pairs)
    assert m.level == canm.classify(m.delta0) and m.t_f == m.t_f_pairs[k, k]
    assert m.worst == (m.input_names[k], m.output_names[k])
    if which == "he+bio":
        assert m.levels[0][0] == "medium" and m.levels[1][1] == "mild"
        assert m.level == "medium"


# ---------------------------------------------------------------------------- ToyMIMO


@pytest.mark.parametrize("exc", [Step(), PRBS()], ids=["step", "prbs"])
def test_toy_mimo_matrix_shape_names_and_classes(exc):
    plant = ToyMIMO()
    m = canm.delta0(plant, exc, seed=3)
    assert m.shape == m.t_f_pairs.shape == (plant.n_outputs, plant.n_inputs)
    assert m.input_names == ("u1", "u2") and m.output_names == ("x1", "x2")
    # every pair is coupled (u2 reaches x1 through b x1 x2, u1 reaches x2 through d)
    assert np.all(np.isfinite(m.pairs)) and np.all(m.pairs > 0)
    for i in range(2):
        for j in range(2):
            assert m.levels[i][j] == canm.classify(m.pairs[i, j])
            assert m.cases[i][j] == "stable"
            r = m.pair(m.input_names[j], m.output_names[i])
            assert r is m.results[i][j] and r.delta0 == m.pairs[i, j]
    assert m.delta0 == np.max(m.pairs) and m.level == canm.classify(m.delta0)
    assert m.case == "stable"
    frame = m.to_frame()
    assert list(frame.columns) == ["input", "output", "delta0", "level", "case", "t_f"]
    assert len(frame) == 4
    d = m.to_dict()
    assert d["pairs"][1][0] == m.pairs[1, 0] and d["worst"] == list(m.worst)
    assert "u1" in m.summary() and "x2" in m.summary()
    again = canm.delta0(plant, exc, seed=3)
    np.testing.assert_array_equal(again.pairs, m.pairs)  # deterministic
    with pytest.raises(KeyError, match="no pair"):
        m.pair("u3", "x1")


def test_pair_input_steps_one_input_and_holds_the_others():
    plant = ToyMIMO()
    t = time_grid(plant)
    u, before, after = canm.matrix.pair_input(plant, Step(), t, 1, None)
    assert u.shape == (t.size, 2)
    assert np.all(u[:, 0] == plant.u_init[0]) and np.all(u[:, 1] == plant.u_nom[1])
    np.testing.assert_array_equal(before, plant.u_init)
    np.testing.assert_array_equal(after, (plant.u_init[0], plant.u_nom[1]))
    late = Step(t_step_fraction=0.5)
    u, _, _ = canm.matrix.pair_input(plant, late, t, 0, None)
    assert u[0, 0] == plant.u_init[0] and u[-1, 0] == plant.u_nom[0]
    g = canm.matrix.input_streams(np.random.default_rng(0), 2)
    u, before, after = canm.matrix.pair_input(plant, PRBS(), t, 0, g[0])
    assert set(np.unique(u[:, 0])) == set(plant.prbs_range)
    assert np.all(u[:, 1] == plant.u_init[1])
    assert after[0] == plant.u_nom[0] and before[0] == plant.u_init[0]


def test_an_unexcited_input_gives_no_response_and_none_at_all_an_error():
    base = ToyMIMO()
    xs = tuple(base.steady_state(base.u_init))
    # at rest under u_init, and input 2 does not move: its column is constant
    plant = base.replace(x0=xs, u_nom=(0.7, base.u_init[1]))
    m = canm.delta0(plant, Step())
    assert np.all(np.isfinite(m.pairs[:, 0]))
    assert np.all(np.isnan(m.pairs[:, 1]))
    assert [m.levels[i][1] for i in range(2)] == [canm.NO_RESPONSE] * 2
    with pytest.raises(canm.CANMError, match="no input-output pair responds"):
        canm.delta0(base.replace(x0=xs, u_nom=base.u_init), Step())


def test_mimo_bad_requests_name_the_problem():
    with pytest.raises(ValueError, match="operating_inputs"):
        canm.delta0(ToyMIMO(), Step(), canm.CANMOptions(operating_inputs=(0.5,)))
    with pytest.raises(ValueError, match="SISO"):
        canm.delta0_readings(ToyMIMO(), Step(), [canm.CANMOptions()])
    with pytest.raises(ValueError, match="rng"):  # PRBS without a generator
        canm.delta0(ToyMIMO(), PRBS())


# ---------------------------------------------------------------------------- run metrics


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        (isinstance(v, float) and math.isnan(v) and math.isnan(b[k])) or v == b[k]
        for k, v in a.items()
    )


def test_result_metrics_for_siso_match_the_experiment():
    plant = plants.get("bioreactor")
    ss = np.random.SeedSequence(11)
    for exc in (Step(), PRBS()):
        c = types.SimpleNamespace(plant=plant, excitation=exc, canm=canm.CANMOptions())
        want_m, want_t = experiment._delta0(c, ss)
        res = canm.delta0(plant, exc, c.canm, rng=np.random.default_rng(ss))
        got_m, got_t = canm.result_metrics(res)
        assert set(got_m) == {"canm/delta0", "canm/t_f"}
        assert set(got_t) == {"canm_level", "canm_case"}
        assert _same(got_m, want_m) and got_t == want_t
    # Δ0 not asked for, and Δ0 that fails (nothing excited): as the experiment records
    c = types.SimpleNamespace(plant=plant, excitation=Step(), canm=None)
    assert [
        _same(x, y)
        for x, y in zip(
            canm.result_metrics(None), experiment._delta0(c, ss), strict=True
        )
    ] == [True, True]
    rest = plant.replace(u_init=plant.u_nom, x0=tuple(plant.steady_state(plant.u_nom)))
    c = types.SimpleNamespace(plant=rest, excitation=Step(), canm=canm.CANMOptions())
    with pytest.raises(canm.CANMError) as err:
        canm.delta0(rest, Step())
    want = experiment._delta0(c, ss)
    got = canm.result_metrics(err.value)
    assert _same(got[0], want[0]) and got[1] == want[1]


def test_result_metrics_for_mimo_has_one_entry_per_pair():
    a, b = _pairs()["bio+bio"]
    m = canm.delta0(_decoupled(a, b), Step())
    metrics, tags = canm.result_metrics(m)
    assert metrics["canm/delta0"] == m.delta0 and metrics["canm/t_f"] == m.t_f
    assert tags["canm_level"] == m.level and tags["canm_case"] == m.case
    assert metrics["canm/delta0/u_a/X_a"] == m.pairs[0, 0]
    assert math.isnan(metrics["canm/delta0/u_a/X_b"])
    assert tags["canm_level/u_b/X_b"] == m.levels[1][1]
    assert tags["canm_level/u_b/X_a"] == canm.NO_RESPONSE
    assert tags["canm_worst"] == "/".join(m.worst)
    per_pair = [k for k in metrics if k.startswith("canm/delta0/")]
    assert len(per_pair) == 4


# ---------------------------------------------------------------------------- CLI


def test_cli_prints_the_matrix_of_a_mimo_plant(tmp_path, capsys):
    out = tmp_path / "t.csv"
    argv = ["--plants", "tests.mimo_plants:ToyMIMO", "bioreactor", "--csv", str(out)]
    assert cli.main([*argv, "--excitations", "step"]) == 0
    text = capsys.readouterr().out
    for word in ("toy_mimo", "u1", "u2", "x1", "x2", "mild", "maximum", "bioreactor"):
        assert word in text
    df = pd.read_csv(out)
    pairs = df[df["plant"] == "toy_mimo"]
    assert len(pairs) == 4 and set(pairs["input"]) == {"u1", "u2"}
    ref = canm.delta0(ToyMIMO(), Step()).to_frame()
    np.testing.assert_allclose(pairs["delta0"], ref["delta0"])
    assert len(df[df["plant"] == "bioreactor"]) == 1


def test_cli_search_refuses_a_mimo_plant(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--search", "--plants", "tests.mimo_plants:ToyMIMO"])
    assert exc.value.code == 2
    assert "SISO" in capsys.readouterr().err
