"""CANM Δ0 (paper Eqs. 2-8, Table 1): the measure, its cases, the tables and the CLI."""

from __future__ import annotations

import math
from functools import cache
from importlib.metadata import entry_points

import numpy as np
import pandas as pd
import pytest
from canm_plants import LinearSecondOrder, Pendulum, UnstableLinear
from hypothesis import given, settings
from hypothesis import strategies as st

from nlsysid import canm, plants
from nlsysid.cli import canm as cli
from nlsysid.replication import search
from nlsysid.signals import PRBS, Step

EXCITATIONS = (Step(), PRBS())


# ---------------------------------------------------------------------------- classes, options


@pytest.mark.parametrize(
    ("d", "level"),
    [
        (0.0, "mild"),
        (0.3, "mild"),
        (0.3000001, "medium"),
        (0.7, "medium"),
        (0.7000001, "high"),
        (5.0, "high"),
        (math.inf, "high"),
    ],
)
def test_classify_eq8(d, level):
    assert canm.classify(d) == level


@pytest.mark.parametrize("bad", [math.nan, -0.1])
def test_classify_rejects_nan_and_negative(bad):
    with pytest.raises(ValueError, match="non-negative"):
        canm.classify(bad)


@pytest.mark.parametrize(
    ("eigs", "case"),
    [
        ([-1.0, -0.01], "stable"),
        ([2j, -2j], "marginal"),
        ([0.0], "marginal"),
        ([-1.0, 1e-9], "marginal"),
        ([-1.0, 0.1 + 1j], "unstable"),
        ([-3.0, 1e-3], "unstable"),
    ],
)
def test_stability_case(eigs, case):
    assert canm.stability_case(eigs) == case


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("point", "middle"),
        ("lin_x0", "zero"),
        ("normalisation", "std"),
        ("window", "forever"),
        ("band", 0.0),
        ("band", 0.9),
        ("band", "2%"),
        ("n_regions", 0),
        ("n_regions", 2.5),
        ("operating_inputs", ()),
        ("operating_inputs", (1.0, math.nan)),
        ("eig_tol", -1.0),
        ("rtol", 0.0),
    ],
)
def test_unknown_option_values_raise_naming_the_option(field, value):
    with pytest.raises(ValueError, match=rf"CANMOptions\.{field}"):
        canm.CANMOptions(**{field: value})


def test_default_reading_and_search_grid():
    d = canm.CANMOptions()
    assert (d.point, d.lin_x0, d.normalisation, d.band, d.window) == (
        "final",
        "plant",
        "minmax",
        0.02,
        "settling",
    )
    grid = search.readings()
    assert grid[0] == d
    assert len(grid) == len({o.label for o in grid}) == 3 * 2 * 2 * 2 * 2


def test_bad_arguments():
    with pytest.raises(TypeError, match="options"):
        canm.delta0(plants.get("cstr"), Step(), {"point": "final"})
    with pytest.raises(TypeError, match="Excitation"):
        canm.delta0(plants.get("cstr"), "step")
    with pytest.raises(ValueError, match="rng"):  # PRBS without a generator
        canm.delta0(plants.get("cstr"), PRBS())
    with pytest.raises(ValueError, match="excitation"):
        search.table(["cstr"], ["chirp"])


# ---------------------------------------------------------------------------- helpers


def test_settling_time_of_an_exponential():
    t = np.linspace(0, 10, 2001)
    ts, settled = canm.settling_time(t, 1 - np.exp(-t), 1.0, 0.02)
    assert settled and ts == pytest.approx(math.log(50), rel=1e-5)
    ts, settled = canm.settling_time(t[:500], 1 - np.exp(-t[:500]), 1.0, 0.02)
    assert not settled and ts == t[499]


def test_cycle_time_and_integral():
    t = np.linspace(0, 10, 1001)
    assert canm.cycle_time(t, np.cos(2 * t)) == pytest.approx(math.pi, rel=1e-4)
    # no oscillation: falls back to the eigenvalues, then to the record
    assert canm.cycle_time(t, t, [1j, -1j]) == pytest.approx(2 * math.pi)
    assert canm.cycle_time(t, t) == pytest.approx(10.0)
    # the partial last interval is interpolated: continuous in t_end
    assert canm.integral_to(t, t, 4.005) == pytest.approx(4.005**2 / 2, rel=1e-9)


# ---------------------------------------------------------------------------- linear plants


@pytest.mark.parametrize("exc", EXCITATIONS, ids=lambda e: e.name)
@pytest.mark.parametrize(
    "make", [lambda: plants.get("test_first_order"), LinearSecondOrder]
)
def test_linear_plant_has_zero_delta0(make, exc):
    plant = make()
    r = canm.delta0(plant, exc, seed=5)
    assert r.case == "stable" and r.delta0 == pytest.approx(0.0, abs=1e-9)
    # every reading that starts both models at x0 ("point" starts the linear model
    # elsewhere on purpose); the search evaluates them on one simulation
    df = search.interpretation_search([plant], [exc], seed=5)
    same_start = df[df["lin_x0"] == "plant"]
    assert len(same_start) == len(search.readings()) // 2
    assert (same_start["case"] == "stable").all()
    assert same_start["delta0"].abs().max() < 1e-9
    assert df["paper_delta0"].isna().all() and not df["class_match"].any()


@pytest.mark.parametrize("exc", EXCITATIONS, ids=lambda e: e.name)
def test_unstable_linear_plant_has_zero_delta0_in_every_region(exc):
    r = canm.delta0(UnstableLinear(), exc, seed=5)
    assert r.case == "unstable"
    assert r.n_regions == 10
    # a region near the record's minimum has a small normalised area: looser per region
    assert np.all(np.abs(r.region_delta0) < 1e-8)
    assert r.delta0 == pytest.approx(0.0, abs=1e-9)


# ---------------------------------------------------------------------------- small steps


@cache
def _nominal_state(name: str) -> tuple[float, ...]:
    plant = plants.get(name)
    return tuple(plant.steady_state(plant.u_nom))


def _small_step_delta0(name: str, eps: float) -> float:
    base = plants.get(name)
    u0 = base.u_nom[0]
    span = base.prbs_range[1] - base.prbs_range[0]
    # start at rest at the nominal point (three-tank: levels positive, the root smooth)
    plant = plants.get(
        name, u_init=(u0,), u_nom=(u0 + eps * span,), x0=_nominal_state(name)
    )
    return canm.delta0(plant, Step()).delta0


@pytest.mark.parametrize("name", plants.PAPER_PLANTS)
@settings(max_examples=6, deadline=None, derandomize=True)
@given(eps=st.floats(0.003, 0.1), sign=st.sampled_from((-1.0, 1.0)))
def test_delta0_vanishes_with_the_step_amplitude(name, eps, sign):
    # Δ0 is first order in the amplitude (second-order error / first-order response), so
    # Δ0(eps) <= C eps and a ten times smaller step gives a markedly smaller Δ0
    d = _small_step_delta0(name, sign * eps)
    d_small = _small_step_delta0(name, sign * eps / 10)
    assert d <= 1.0 * eps
    assert d_small <= 0.3 * d + 1e-5


# ---------------------------------------------------------------------------- marginal, unstable


def test_marginal_pendulum_uses_one_cycle():
    plant = Pendulum()
    r = canm.delta0(plant, Step())
    assert r.case == "marginal"
    np.testing.assert_allclose(np.abs(r.eigenvalues.imag), plant.w0)
    assert r.t_f == pytest.approx(canm.cycle_time(r.t, r.y_true))
    # the small-amplitude period; the swing of 0.2 rad lengthens it by ~0.25 %
    assert r.t_f == pytest.approx(2 * math.pi / plant.w0, rel=0.005)
    assert r.t_f > 2 * math.pi / plant.w0
    assert 0 < r.delta0 < 0.05 and r.level == "mild"
    assert (
        canm.delta0(plant, Step(), canm.CANMOptions(window="horizon")).t_f
        == plant.horizon
    )


def _cstr_beyond_hopf(u_nom: float = 121.0):
    base = plants.get("cstr")
    x = base.steady_state((110.0,))
    for q in (113.0, 116.0, 118.0, 120.0):  # continuation along the hot branch
        x = base.steady_state((q,), x_guess=x)
    return plants.get("cstr", u_init=(120.0,), u_nom=(u_nom,), x0=tuple(x))


def test_unstable_cstr_beyond_the_hopf_point():
    plant = _cstr_beyond_hopf()
    opt = canm.CANMOptions(point="initial")
    r = canm.delta0(plant, Step(), opt)
    assert r.case == "unstable"
    assert np.max(r.eigenvalues.real) > 0.5  # ~0.78 +- 1.37j 1/min at qc = 120
    assert r.n_regions == 10
    np.testing.assert_allclose(np.diff(r.region_bounds), plant.horizon / 10)
    assert np.isfinite(r.delta0) and r.t_f == plant.horizon
    assert r.delta0 == pytest.approx(0.022984, rel=2e-3)
    assert canm.delta0(plant, Step(), opt).delta0 == r.delta0  # deterministic
    # each region's linear model restarts from the true state: one sample after a region
    # boundary the two responses agree closely although they drift apart within regions
    k = np.searchsorted(r.t, r.region_bounds[1:-1]) + 1
    assert np.max(np.abs(r.y_lin[k] - r.y_true[k])) < 1e-3
    assert np.max(np.abs(r.y_lin - r.y_true)) > 1.0
    # under the default reading P is where the plant ends up: the extinguished, stable
    # low-temperature state (the hot steady state is left for good)
    d = canm.delta0(plant, Step())
    assert d.case == "stable" and d.x_op[1] < 360.0


def test_unstable_bioreactor_saddle():
    base = plants.get("bioreactor")
    saddle = base.steady_state((0.27,), x_guess=(0.8057, 1.9858))
    np.testing.assert_allclose(saddle, (0.8057, 1.9858), atol=1e-4)
    plant = plants.get("bioreactor", u_init=(0.27,), u_nom=(0.265,), x0=tuple(saddle))
    r = canm.delta0(plant, Step(), canm.CANMOptions(point="initial"))
    assert r.case == "unstable" and r.n_regions == 10
    assert r.delta0 == pytest.approx(0.0034259, rel=2e-3)
    assert r.y_true[-1] > 1.5  # it leaves the saddle for the high-biomass branch


def test_nothing_excited_is_an_error():
    base = plants.get("bioreactor")
    xs = tuple(base.steady_state(base.u_nom))
    plant = plants.get("bioreactor", u_init=base.u_nom, x0=xs)
    with pytest.raises(canm.NoResponseError, match="constant") as err:
        canm.delta0(plant, Step())
    assert isinstance(err.value, canm.CANMError)  # the SISO contract stays


# ---------------------------------------------------------------------------- operating points


def test_several_operating_points_average_eq3():
    plant = plants.get("bioreactor")
    opt = canm.CANMOptions(operating_inputs=(0.25, 0.30))
    r = canm.delta0(plant, Step(), opt)
    assert len(r.points) == 2
    assert r.delta0 == pytest.approx(np.mean([p.delta0 for p in r.points]))
    assert r.level == canm.classify(r.delta0)
    # each point is the step of the same size started at rest at its own steady state
    a, b = Step().levels(plant)
    for u_j, p in zip(opt.operating_inputs, r.points, strict=True):
        shifted = plants.get(
            "bioreactor",
            u_init=(u_j,),
            u_nom=(u_j + b - a,),
            x0=tuple(plant.steady_state((u_j,))),
        )
        alone = canm.delta0(shifted, Step())
        assert p.delta0 == pytest.approx(alone.delta0, rel=1e-6)
    lin = canm.delta0(
        LinearSecondOrder(), Step(), opt.replace(operating_inputs=(-0.3, 0.0))
    )
    assert [p.x_op[0] for p in lin.points] != [0.0, 0.0]
    assert lin.delta0 == pytest.approx(0.0, abs=1e-9)


# ---------------------------------------------------------------------------- paper plants


def test_delta0_does_not_depend_on_the_sample_time():
    # backs the per-plant sample times: halving dt moves Δ0 by far less than its digits
    for name in plants.PAPER_PLANTS:
        plant = plants.get(name)
        for exc in EXCITATIONS:
            a = canm.delta0(plant, exc, seed=0).delta0
            b = canm.delta0(plant.replace(dt=plant.dt / 2), exc, seed=0).delta0
            assert b == pytest.approx(a, rel=2e-3), (name, exc.name)


def test_default_table_is_deterministic():
    df = search.table(seed=0)
    assert list(df.columns) == list(search.TABLE_COLUMNS)
    assert len(df) == 10
    assert list(df["plant"].unique()) == list(plants.PAPER_PLANTS)
    assert set(df["level"]) <= set(canm.LEVELS)
    assert set(df["case"]) <= set(canm.CASES)
    assert np.all(np.isfinite(df["delta0"])) and np.all(df["t_f"] > 0)
    assert df["paper_delta0"].notna().all()
    pd.testing.assert_frame_equal(df, search.table(seed=0))
    other = search.table(seed=1)
    step = df["excitation"] == "step"
    pd.testing.assert_frame_equal(df[step], other[step])  # a step draws nothing
    assert not np.allclose(df.loc[~step, "delta0"], other.loc[~step, "delta0"])


def test_result_carries_the_responses():
    plant = plants.get("heat_exchanger")
    r = canm.delta0(plant, Step())
    n = round(plant.horizon / plant.dt) + 1
    assert r.t.shape == r.y_true.shape == r.y_lin.shape == r.u.shape == (n,)
    assert r.y_true[0] == r.y_lin[0] == plant.x0[1]  # same initial state
    assert r.settled and 0 < r.t_f < plant.horizon
    frame = r.to_frame()
    assert list(frame.columns) == ["t", "u", "y_true", "y_lin", "in_window"]
    assert frame["in_window"].sum() == np.sum(r.t <= r.t_f)
    d = r.to_dict()
    assert (d["plant"], d["delta0"], d["level"], d["t_f"]) == (
        "heat_exchanger",
        r.delta0,
        r.level,
        r.t_f,
    )
    assert d["reading"] == canm.CANMOptions().label and d["u_op"] == list(r.u_op)
    assert f"{r.delta0:.4g}" in r.summary() and r.level in r.summary()


# ---------------------------------------------------------------------------- search


def test_interpretation_search_one_cell():
    df = search.interpretation_search(["bioreactor"], ["step"], seed=0)
    assert len(df) == len(search.readings())
    assert set(df["reading"]) == {o.label for o in search.readings()}
    assert (df["error"] == "").all()
    assert (df["paper_delta0"] == 0.055).all()
    rel = (df["delta0"] - 0.055).abs() / 0.055
    np.testing.assert_allclose(df["rel_error"], rel)
    assert (df["value_match"] == (rel <= canm.VALUE_RTOL)).all()
    assert (df["class_match"] == (df["level"] == "mild")).all()
    summary = search.search_summary(df)
    assert len(summary) == 1
    row = summary.iloc[0]
    assert row["n_readings"] == len(df)
    assert row["default_delta0"] == pytest.approx(
        canm.delta0(plants.get("bioreactor"), Step()).delta0
    )


def test_search_summary_says_none():
    df = pd.DataFrame(
        {
            "plant": ["p", "p", "q"],
            "excitation": ["step"] * 3,
            "reading": [canm.CANMOptions().label, "other", canm.CANMOptions().label],
            "delta0": [0.5, 0.2, 0.31],
            "level": ["medium", "mild", "medium"],
            "paper_delta0": [0.3, 0.3, 0.3],
            "paper_level": ["mild", "mild", "mild"],
            "rel_error": [2 / 3, 1 / 3, 1 / 30],
            "value_match": [False, False, True],
            "class_match": [False, True, False],
        }
    )
    s = search.search_summary(df).set_index("plant")
    assert s.loc["p", "value_readings"] == "none" and s.loc["p", "n_value_match"] == 0
    assert s.loc["p", "n_class_match"] == 1 and s.loc["p", "closest_reading"] == "other"
    assert s.loc["q", "value_readings"] == canm.CANMOptions().label


# ---------------------------------------------------------------------------- CLI


def test_console_script_is_declared():
    eps = entry_points(group="console_scripts", name="nlsysid-canm")
    assert [ep.value for ep in eps] == ["nlsysid.cli.canm:main"]


def test_cli_prints_and_writes_the_table(tmp_path, capsys):
    out = tmp_path / "t.csv"
    assert cli.main(["--plants", "cstr,bioreactor", "--csv", str(out)]) == 0
    text = capsys.readouterr().out
    assert "final/plant/minmax/0.02/settling" in text
    for word in ("cstr", "bioreactor", "prbs", "stable", "0.68", "medium"):
        assert word in text
    df = pd.read_csv(out)
    assert list(df.columns) == list(search.TABLE_COLUMNS) and len(df) == 4
    ref = search.table(["cstr", "bioreactor"])
    np.testing.assert_allclose(df["delta0"], ref["delta0"])


def test_cli_reading_flags(capsys):
    args = [
        "--plants",
        "bioreactor",
        "--excitations",
        "step",
        "--point",
        "initial",
        "--normalisation",
        "none",
        "--band",
        "0.05",
        "--window",
        "horizon",
    ]
    assert cli.main(args) == 0
    assert "initial/plant/none/0.05/horizon" in capsys.readouterr().out


def test_cli_search_writes_csv_and_markdown(tmp_path, capsys):
    args = [
        "--search",
        "--plants",
        "bioreactor",
        "--excitations",
        "step",
        "--out",
        str(tmp_path),
    ]
    assert cli.main(args) == 0
    text = capsys.readouterr().out
    assert "bioreactor" in text and "wrote" in text
    df = pd.read_csv(tmp_path / "canm_search.csv")
    assert len(df) == len(search.readings())
    assert (tmp_path / "canm_search_summary.csv").exists()
    assert "## Summary" in (tmp_path / "canm_search.md").read_text()


@pytest.mark.parametrize(
    "argv",
    [
        ["--point", "middle"],
        ["--band", "x"],
        ["--band", "0.9"],
        ["--window", "all"],
        ["--plants", "nope"],
        ["--seed", "one"],
        ["--bogus"],
        ["--n-regions", "0"],
    ],
)
def test_cli_bad_flags_are_argparse_errors(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    assert "error" in capsys.readouterr().err


def test_cli_help(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for flag in (
        "--point",
        "--normalisation",
        "--band",
        "--window",
        "--seed",
        "--plants",
        "--csv",
        "--search",
        "--out",
    ):
        assert flag in text
