"""The Cascaded Tanks plant, the study's pieces, its table and its command."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from nlsysid import io
from nlsysid.data import Trajectory
from nlsysid.plants import REGISTRY
from nlsysid.plants.cascaded_tanks import CascadedTanks, batch_rhs, sroot
from nlsysid.simulate import simulate
from nlsysid.studies import cascaded_tanks as study


@pytest.fixture(scope="module")
def cascaded_tanks_data(tmp_path_factory):
    """The shared Cascaded Tanks copy through the loader; skip when it is absent."""
    try:
        csv_path = io.cascaded_tanks_csv()
    except io.DataUnavailableError as err:
        pytest.skip(f"shared Cascaded Tanks data absent: {err}")
    return io.load_cascaded_tanks(
        data_dir=csv_path, cache_dir=tmp_path_factory.mktemp("nb_cache")
    )


def multisine(n: int, dt: float, seed: int = 0) -> np.ndarray:
    """A small random-phase multisine around 2.8 V (like the benchmark's input)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    f = np.arange(1, 12) / (n * dt)
    ph = rng.uniform(0, 2 * np.pi, f.size)
    u = np.sin(2 * np.pi * f[None, :] * t[:, None] + ph).sum(axis=1)
    return 2.8 + 1.2 * u / np.abs(u).max()


# ---------------------------------------------------------------------- plant


def test_registers_under_its_name():
    assert REGISTRY["cascaded_tanks"] is CascadedTanks


def test_parameters_have_provenance():
    info = CascadedTanks.param_info()
    sourced = {"y_max", "a1", "a3"}  # the 10 V clip; Torricelli's exponent 0.5
    assert all(info[k]["provenance"] == "sourced" for k in sourced)
    assert all(v["provenance"] == "chosen" for k, v in info.items() if k not in sourced)
    assert set(CascadedTanks.greybox_params) <= set(info)
    assert "k2" not in CascadedTanks.greybox_params  # the normalisation of x1


@pytest.mark.parametrize("overflow", [True, False])
@pytest.mark.parametrize("x", [(5.0, 5.0), (10.01, 10.49), (2e-4, 3.0), (1.0, 0.2)])
@pytest.mark.parametrize("exponents", [(0.5, 0.5), (0.9, 0.7)])
def test_jacobian_matches_finite_differences(x, overflow, exponents):
    a1, a3 = exponents
    p = CascadedTanks(h0=0.3, u0=0.4, overflow=overflow, a1=a1, a3=a3)
    a, b = p.jacobian(x, [3.0])
    af, bf = p.jacobian_fd(x, [3.0])
    np.testing.assert_allclose(a, af, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(b, bf, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("overflow", [True, False])
@pytest.mark.parametrize("u", [1.0, 3.0, 6.0])
@pytest.mark.parametrize("a1", [0.5, 0.9])
def test_steady_state(u, overflow, a1):
    p = CascadedTanks(
        h0=-0.5, u0=0.3, overflow=overflow, a1=a1, a3=0.7 if a1 != 0.5 else 0.5
    )
    x = p.steady_state([u])
    np.testing.assert_allclose(p.rhs(0.0, x, np.array([u])), 0.0, atol=1e-10)
    if overflow:
        assert x[0] <= p.x1_max + 0.1 and x[1] <= p.x2_max + 0.1
    else:
        r1 = p.k4 * (u - p.u0) / p.k1
        np.testing.assert_allclose(x[0], r1 ** (1.0 / a1))


def test_overflow_limits_the_levels_and_the_sensor_clips():
    p = CascadedTanks()
    t = np.arange(0, 3000.0, 4.0)
    traj = simulate(p, t, np.full(t.size, 8.0), (5.0, 5.0), check_input=False)
    assert traj.x[:, 0].max() < p.x1_max + 0.5  # the upper tank spills
    assert traj.x[:, 1].max() < p.x2_max + 0.5  # and so does the lower one
    assert traj.y.max() == pytest.approx(p.y_max)  # the sensor clips at 10 V
    no = simulate(
        p.replace(overflow=False),
        t,
        np.full(t.size, 8.0),
        (5.0, 5.0),
        check_input=False,
    )
    assert no.x[:, 0].max() > p.x1_max + 5.0


def test_sroot_is_continuous_and_finite_at_zero():
    h = np.array([-1e-3, 0.0, 1e-3 - 1e-12, 1e-3, 4.0])
    r = sroot(h)
    assert np.all(np.isfinite(r)) and r[1] == 0.0 and r[-1] == 2.0
    assert r[2] == pytest.approx(r[3], rel=1e-6)


@pytest.mark.parametrize("exponents", [(0.5, 0.5), (0.9, 0.7)])
def test_batch_rhs_agrees_with_rhs(exponents):
    p = CascadedTanks(h0=0.2, u0=0.5, x1_max=6.0, a1=exponents[0], a3=exponents[1])
    rng = np.random.default_rng(0)
    x = rng.uniform(0.0, 11.0, size=(20, 2))
    u = rng.uniform(0.0, 6.0, size=20)
    d1, d2 = batch_rhs(dict(p.params), x[:, 0], x[:, 1], u)
    ref = np.array(
        [p.rhs(0.0, xi, np.array([ui])) for xi, ui in zip(x, u, strict=True)]
    )
    np.testing.assert_allclose(np.column_stack([d1, d2]), ref, rtol=1e-12, atol=1e-15)


def test_key_terms_use_the_fitted_offset():
    p = CascadedTanks(h0=1.0, x1_max=4.0)
    x = np.array([[4.0, 3.0], [1.0, 8.0]])
    u = np.ones((2, 1))
    names = [kt.name for kt in p.key_terms]
    assert names == ["sqrt(x1)", "sqrt(x2+h0)", "q1(x1)", "q2(x2)"]
    np.testing.assert_allclose(p.key_terms[1](x, u, p)[:, 0], [2.0, 3.0])
    q1 = p.key_terms[2](x, u, p)[:, 0]
    assert q1[0] > 0 and q1[1] < 1e-12


def test_upper_level_scale_is_not_identifiable():
    """x1 -> a x1 with k1 -> sqrt(a) k1, k2 -> k2/sqrt(a), k4 -> a k4: same output."""
    p = CascadedTanks(x1_max=7.0, h0=0.3)
    a = 2.5
    q = p.replace(
        k1=p.k1 * math.sqrt(a),
        k2=p.k2 / math.sqrt(a),
        k4=p.k4 * a,
        x1_max=p.x1_max * a,
        overflow_width=p.overflow_width * a,
        overflow_rate=p.overflow_rate,
        k5=p.k5 / a,
    )
    t = np.arange(300) * 4.0
    u = multisine(t.size, 4.0)
    y1 = simulate(p, t, u, (5.0, 5.0), check_input=False).y
    y2 = simulate(q, t, u, (5.0 * a, 5.0), check_input=False).y
    np.testing.assert_allclose(y1, y2, atol=1e-5)


# ---------------------------------------------------------------------- study pieces


def test_simulate_rk4_agrees_with_lsoda():
    p = CascadedTanks(x1_max=6.0, h0=0.2, u0=0.3)
    t = np.arange(250) * 4.0
    u = multisine(t.size, 4.0, seed=1)
    ref = simulate(p, t, u, (5.0, 5.0), check_input=False).x
    x = p.simulate_rk4(u, np.array([5.0, 5.0]), 4.0)[:, 0]
    np.testing.assert_allclose(x, ref, atol=2e-3)
    # several parameter sets in one pass
    xs = p.simulate_rk4(u, np.array([5.0, 5.0]), 4.0, params={"k3": [0.05, 0.06]})
    assert xs.shape == (t.size, 2, 2)
    np.testing.assert_allclose(xs[:, 0], x)
    assert not np.allclose(xs[:, 1], x)


def test_prefit_recovers_a_simulated_plant():
    true = CascadedTanks(k1=0.04, k3=0.06, k4=0.045, h0=0.5)
    t = np.arange(300) * 4.0
    u = multisine(t.size, 4.0, seed=2)
    data = simulate(true, t, u, (4.0, 5.0), check_input=False)
    data = Trajectory(t=data.t, u=data.u, y=data.y)  # input/output only
    res = study.prefit_greybox(
        data, params=("k1", "k3", "k4", "h0"), n_starts=1, max_nfev=15
    )
    assert res.rmse < 1e-4
    for k in ("k1", "k3", "k4", "h0"):
        assert res.plant.params[k] == pytest.approx(true.params[k], rel=1e-3), k
    np.testing.assert_allclose(res.x0, [4.0, 5.0], atol=1e-3)  # the initial state too
    assert res.plant.x0 == tuple(res.x0)
    assert len(res.starts) == 1


def test_clipped_and_rmse_scores():
    y = np.array([1.0, 9.995, 10.0, 5.0])
    np.testing.assert_array_equal(study.clipped(y), [False, True, True, False])
    a, b = study.rmse_scores(np.zeros(4), np.array([1.0, 1.0, 3.0, 3.0]), n_init=2)
    assert a == pytest.approx(math.sqrt(5.0)) and b == pytest.approx(3.0)
    # a free run that diverged anywhere, the warm-up included, scores inf on both
    assert study.rmse_scores(np.zeros(3), np.array([np.nan, 0.0, 0.0]), n_init=1) == (
        math.inf,
        math.inf,
    )


def test_refine_record_holds_input_and_masks_clipped_samples():
    p = CascadedTanks()
    t = np.arange(6) * 4.0
    y = np.array([5.0, 6.0, 10.0, 10.0, 8.0, 7.0])[:, None]
    rec = Trajectory(t=t, u=np.arange(6.0)[:, None], y=y)
    fine, mask = study.refine_record(p, np.array([5.0, 5.0]), rec, 4)
    assert fine.n_samples == 21 and fine.x.shape == (21, 2)
    np.testing.assert_array_equal(fine.u[:4, 0], 0.0)
    np.testing.assert_array_equal(fine.u[4:8, 0], 1.0)
    np.testing.assert_allclose(
        fine.x[::4, 1], y[:, 0]
    )  # the measured level on the grid
    # within one interval of samples 2 and 3 nothing is trained on
    assert not mask[4:17].any() and mask[:4].all() and mask[17:].all()


def test_recorded_input_excitation():
    exc = study.RecordedInput(values=(1.0, 2.0, 3.0))
    np.testing.assert_array_equal(exc.sample(np.arange(3.0))[:, 0], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="3 samples, the grid 2"):
        exc.sample(np.arange(2.0))


def _fake_result() -> study.StudyResult:
    t = np.arange(1024) * 4.0
    rec = Trajectory(t=t, u=np.ones((1024, 1)), y=np.linspace(3, 8, 1024)[:, None])
    data = io.BenchmarkData(rec, rec, 50, 4.0, "fake")
    rows = [
        study.make_row(
            "train_mean",
            "train-mean predictor",
            rec.y[:, 0],
            np.full(1024, 5.5),
            n_init=50,
        ),
        study.make_row("nl2sq", "NL2SQ", rec.y[:, 0], rec.y[:, 0] + 0.3, n_init=50),
        study.make_row("arx", "ARX", rec.y[:, 0], np.full(1024, np.nan), n_init=50),
    ]
    preds = {"nl2sq": rec.y[:, 0] + 0.3, "arx": np.full(1024, np.nan)}
    return study.StudyResult(rows, preds, data, None, None, None, study.StudySettings())


def test_results_table_and_numbers():
    res = _fake_result()
    frame = study.results_frame(res)
    assert list(frame.columns) == [
        "source",
        "model",
        "method",
        "rmse_1024",
        "rmse_nb",
        "status",
    ]
    assert (frame["source"] == "published").sum() == len(study.PUBLISHED)
    assert frame["rmse_1024"].is_monotonic_increasing  # diverged (inf) last
    md = study.results_markdown(res)
    assert "| **NL2SQ** | ours | 0.300 | 0.300 | ok |" in md
    assert "| **ARX** | ours | diverged | — | diverged |" in md
    assert "below the PNLSS 0.450 V" in md
    nums = res.numbers()
    json.dumps(nums, allow_nan=False)  # serialisable, no NaN/inf
    assert nums["best"] == {"method": "nl2sq", "rmse_1024": pytest.approx(0.3)}
    assert nums["beats_pnlss"] is True
    fig = study.plot_test_record(res)
    ax = fig.axes[0]
    assert ax.get_ylabel() == "lower-tank level y [V]"
    assert fig.axes[1].get_xlabel() == "time t [s]"
    assert fig.legends and "measured" in [
        t.get_text() for t in fig.legends[0].get_texts()
    ]


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"n3arx_seeds": 0}, "n3arx_seeds"),
        ({"seed": -1}, "seed"),
        ({"n_sub": 4}, "n_sub"),
        ({"methods": ()}, "methods"),
        ({"n3arx": {"width": 0}}, "n3arx: .*width"),
        ({"ksindyc": {"threshold": -1.0}}, "ksindyc: .*threshold"),
        ({"sindyc": {"no_such_setting": 1}}, "sindyc: .*no_such_setting"),
        ({"greybox_params": ("k1", "k9")}, "greybox_params: .*k9"),
        ({"greybox_params": ()}, "greybox_params: empty"),
    ],
)
def test_bad_study_settings_fail_at_construction(changes, match):
    with pytest.raises(ValueError, match=match):
        study.StudySettings.quick(**changes)


def test_a_method_that_fails_is_a_row_and_the_others_are_kept(cascaded_tanks_data):
    """N3ARX with more regressors than the estimation record has samples: its fit raises;
    the study records it as failed and keeps ARX's row (nothing finished is lost)."""
    settings = study.StudySettings.quick(
        methods=("arx", "n3arx"), n3arx={"na": 900, "nb": 900, "width": 4}
    )
    res = study.run_study(cascaded_tanks_data, settings)
    by = {r["method"]: r for r in res.rows}
    assert by["n3arx"]["status"] == "failed"
    assert "fewer training samples" in by["n3arx"]["details"][0]["error"]
    assert by["arx"]["status"] == "ok" and np.isfinite(by["arx"]["rmse_1024"])
    assert json.dumps(res.numbers(), allow_nan=False)


def test_quick_settings_are_smaller():
    q, f = study.StudySettings.quick(), study.StudySettings()
    assert q.prefit_starts < f.prefit_starts and q.nl2sq_nfev < f.nl2sq_nfev
    assert study.StudySettings.quick(seed=3).seed == 3
    with pytest.raises(ValueError, match="unknown method"):
        study.StudySettings(methods=("foo",))


def test_attempt_keeps_data_errors_and_raises_programming_errors():
    def fail(err: Exception) -> None:
        raise err

    out = study.attempt(fail, ValueError("singular"))
    assert out.value is None and isinstance(out.error, ValueError)
    assert study.attempt(lambda a, b=0: a + b, 1, b=2).value == 3
    for err in (NotImplementedError("todo"), RecursionError(), TypeError("bad")):
        with pytest.raises(type(err)):
            study.attempt(fail, err)


def _simulated_benchmark(n: int = 300) -> io.BenchmarkData:
    t = np.arange(n) * 4.0
    recs = []
    for seed, name in ((3, "estimation"), (4, "test")):
        sim = simulate(
            CascadedTanks(), t, multisine(n, 4.0, seed), (4.0, 5.0), check_input=False
        )
        recs.append(Trajectory(t=sim.t, u=sim.u, y=sim.y, name=name))
    return io.BenchmarkData(recs[0], recs[1], 50, 4.0, "simulated")


def test_a_failed_grey_box_fails_its_rows_and_keeps_the_others(monkeypatch):
    """The grey box raises: NL2SQ is a failed row, kSINDYc (which regresses on its
    state estimate) too, with the reason; ARX(2,2) is fitted and scored all the same."""

    def broken(*args, **kwargs):
        raise np.linalg.LinAlgError("singular normal equations")

    monkeypatch.setattr(
        "nlsysid.studies.cascaded_tanks.study.fit_greybox", broken, raising=True
    )
    data = _simulated_benchmark()
    settings = study.StudySettings.quick(methods=("nl2sq", "ksindyc", "arx22"))
    res = study.run_study(data, settings)
    by = {r["method"]: r for r in res.rows}
    assert [r["method"] for r in res.rows] == [
        "train_mean",
        "nl2sq",
        "ksindyc",
        "arx22",
    ]
    assert by["nl2sq"]["status"] == "failed" and by["nl2sq"]["rmse_1024"] == math.inf
    assert by["nl2sq"]["details"]["error"] == ("LinAlgError: singular normal equations")
    assert "the grey-box fit failed: singular" in by["ksindyc"]["details"]["error"]
    assert by["arx22"]["status"] == "ok"
    assert by["arx22"]["rmse_1024"] < by["train_mean"]["rmse_1024"]
    assert res.greybox is None and res.prefit is None and res.delta0 is None
    assert np.isnan(res.predictions["nl2sq"]).all()
    assert res.best()["method"] == "arx22"


# ---------------------------------------------------------------------- the command


def test_cli_help_and_errors(monkeypatch, tmp_path, capsys):
    from nlsysid.cli import cascaded_tanks as cli

    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    assert "Cascaded Tanks" in capsys.readouterr().out
    assert cli.main(["--methods", "bogus"]) == 2
    assert "unknown method" in capsys.readouterr().err
    # settings fail before the data are loaded (none is found here, see below)
    assert cli.main(["--n3arx-seeds", "0", "--data-dir", str(tmp_path)]) == 2
    assert "error: --n3arx-seeds: expected an integer >= 1" in capsys.readouterr().err
    assert cli.main(["--seed", "-1", "--data-dir", str(tmp_path)]) == 2
    assert "error: --seed: expected a non-negative integer" in capsys.readouterr().err
    monkeypatch.setenv(io.SHARED_DATA_ENV, str(tmp_path))
    assert cli.main(["--quick", "--out", str(tmp_path / "o")]) == 1
    assert "Cascaded Tanks data not found" in capsys.readouterr().err
    assert cli.default_out().parts[-2:] == ("replication", "cascaded_tanks")


def test_study_estimates_the_outlet_exponents():
    assert {"a1", "a3"} <= set(study.StudySettings().greybox_params)
    assert set(CascadedTanks.greybox_params) <= set(
        study.StudySettings().greybox_params
    )


class _StubGreybox:
    """A fitted grey box's stand-in: its free run is the record's output + 0.1 V."""

    def simulate(self, record):
        return record.with_(y=record.y + 0.1)


def test_residual_figure():
    res = _fake_result()
    assert study.plot_residuals(res) is None  # no grey box, no figure
    res.greybox = _StubGreybox()
    fig = study.plot_residuals(res)
    ax_t, ax_y = fig.axes[:2]
    assert ax_t.get_xlabel() == "time t [s]"
    assert ax_y.get_xlabel() == "measured level y [V]"
    e_est = ax_t.lines[0].get_ydata()
    np.testing.assert_allclose(e_est, 0.1, atol=1e-12)  # simulated minus measured
    e_test = ax_t.lines[1].get_ydata()
    np.testing.assert_allclose(e_test, 0.3, atol=1e-12)  # the fake nl2sq prediction
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert texts == [
        "estimation record (RMSE 0.100 V)",
        "test record (RMSE 0.300 V)",
    ]


def test_write_outputs(tmp_path):
    from nlsysid.cli import cascaded_tanks as cli

    paths = cli.write_outputs(_fake_result(), tmp_path / "out")
    # the fake result has no grey box, so no residual figure
    expected = sorted(n for n in cli.OUTPUTS if n != "residuals.png")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == expected
    assert paths["test_output.pdf"].read_bytes()[:4] == b"%PDF"
    assert (
        json.loads(paths["results.json"].read_text())["benchmark"] == "cascaded_tanks"
    )
    assert "test RMSE [V], all 1024" in paths["table.md"].read_text()


# ---------------------------------------------------------------------- measured data


def test_greybox_prefit_on_measured_data(cascaded_tanks_data):
    """One short pre-fit start already beats the PNLSS model's 0.45 V on the test record."""
    data = cascaded_tanks_data
    res = study.prefit_greybox(data.train, n_starts=1, max_nfev=15)
    x = res.plant.simulate_rk4(data.test.u, res.x0, data.sampling_time)[:, 0]
    y = np.minimum(x[:, 1], res.plant.y_max)
    rmse_1024, rmse_974 = study.rmse_scores(data.test.y, y)
    assert rmse_1024 < study.PNLSS_RMSE and rmse_974 < study.PNLSS_RMSE
    # x2_max (lower-tank overflow, at the level where the masked, clipped samples lie)
    # is hardly identifiable here: it may drift, but within the pre-fit's factor of its
    # start (unbounded, it can drift to inf, and no plant takes an inf)
    start = CascadedTanks().params
    for name, value in res.starts[0]["final"].items():
        if start[name] > 0:
            assert start[name] / 1e6 <= value <= start[name] * 1e6, name


@pytest.mark.slow
def test_quick_study_end_to_end(cascaded_tanks_data, tmp_path):
    res = study.run_study(cascaded_tanks_data, study.StudySettings.quick())
    by = {r["method"]: r for r in res.rows}
    assert set(by) == {"train_mean", *study.KNOWN}
    assert res.best()["rmse_1024"] < study.PNLSS_RMSE
    for m in study.KNOWN:
        assert by[m]["rmse_1024"] < 0.5 * by["train_mean"]["rmse_1024"], m
    assert res.delta0["class"] in ("mild", "medium", "high")
    from nlsysid.cli import cascaded_tanks as cli

    cli.write_outputs(res, tmp_path)
    assert (tmp_path / "test_output.png").stat().st_size > 0


# ---------------------------------------------------------------------- issue 26: new rows


class _RK4Greybox:
    """A fitted NL2SQ grey box's stand-in: the plant's clipped RK4 run from ``x[0]``
    (or its ``x0_``)."""

    def __init__(self, plant: CascadedTanks, x0) -> None:
        self.plant_, self.x0_ = plant, np.asarray(x0, dtype=float)
        self.params_ = {}

    def simulate(self, record):
        x0 = self.x0_ if record.x is None else record.x[0]
        x = self.plant_.simulate_rk4(record.u, x0, record.dt, n_sub=8)[:, 0]
        return record.with_(y=np.minimum(x[:, [1]], self.plant_.y_max))


def _changed_after(record: Trajectory, k: int, by: float = 2.0) -> Trajectory:
    y = record.y.copy()
    y[k:] += by
    return record.with_(y=y)


def test_compiled_rk4_matches_batch_rhs_and_the_correction_adds_to_x2():
    """The numba kernel is RK4 on batch_rhs (one NumPy step here); a correction
    coefficient on the term "1" adds its value to x2' and leaves x1' alone."""
    p = CascadedTanks(a1=0.6, a3=0.4)
    x0 = np.array([6.0, 4.0])
    h = 4.0
    x = p.simulate_rk4(np.array([3.0, 3.0]), x0, h, n_sub=1)[1, 0]
    prm = dict(p.params)

    def f(z):
        return np.array(batch_rhs(prm, z[0], z[1], 3.0))

    k1 = f(x0)
    k2 = f(x0 + 0.5 * h * k1)
    k3 = f(x0 + 0.5 * h * k2)
    k4 = f(x0 + h * k3)
    np.testing.assert_allclose(x, x0 + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), rtol=1e-12)
    c = np.zeros(7)
    c[0] = 1e-3
    xc = p.simulate_rk4(np.full(3, 3.0), x0, h, correction=c)
    x_ = p.simulate_rk4(np.full(3, 3.0), x0, h)
    np.testing.assert_allclose(xc[:, 0, 0], x_[:, 0, 0], rtol=1e-12)
    assert xc[-1, 0, 1] > x_[-1, 0, 1]


def test_window_state_reads_only_the_first_n_init_test_outputs():
    """The nonlinear-benchmarks score: the grey box's state is fitted to test samples
    0-49 only; changing samples 50 on leaves its free run unchanged, changing the
    window moves it."""
    data = _simulated_benchmark(200)
    gb = _RK4Greybox(CascadedTanks(), (4.0, 5.0))
    y_b = study.greybox_window_run(gb, data.test, 50)
    np.testing.assert_array_equal(
        study.greybox_window_run(gb, _changed_after(data.test, 50), 50), y_b
    )
    moved = study.greybox_window_run(gb, _changed_after(data.test, 0, 0.5), 50)
    assert np.abs(moved - y_b).max() > 0.1
    # the true plant from the fitted window state: its free run is the record's
    np.testing.assert_allclose(y_b[50:], data.test.y[50:, 0], atol=0.02)


def test_narx_free_runs_read_no_test_output_and_only_the_window():
    """ARX: the benchmark's free run reads no test output at all; the
    nonlinear-benchmarks run reads only its first n_warmup (<= 50) test outputs."""
    data = _simulated_benchmark(200)
    _, y, y_b, info = study.fit_narx("arx", data.train, data.test, na=2, nb=2)
    _, y2, _, _ = study.fit_narx(
        "arx", data.train, _changed_after(data.test, 0), na=2, nb=2
    )
    np.testing.assert_array_equal(y2, y)
    _, _, y_b2, _ = study.fit_narx(
        "arx", data.train, _changed_after(data.test, 50), na=2, nb=2
    )
    np.testing.assert_array_equal(y_b2, y_b)
    assert info["n_warmup"] <= 50
    with pytest.raises(ValueError, match="warm-up samples"):
        study.fit_narx("arx", data.train, data.test, n_init=1, na=2, nb=2)


def test_hybrid_is_fitted_on_the_estimation_record_only():
    """The hybrid's correction and physical parameters do not change when every test
    output does; its window state does when the window's outputs do."""
    from nlsysid.studies.cascaded_tanks import study as mod

    data = _simulated_benchmark(160)
    gb = mod.Run(np.zeros(1), np.zeros(1), "ok", {}, keep=(
        _RK4Greybox(CascadedTanks(k3=0.055), (4.0, 5.0)), None
    ))  # fmt: skip
    settings = study.StudySettings.quick(hybrid_nfev=2)
    a = mod._hybrid(gb, None, data.train, data.test, settings, 50)
    b = mod._hybrid(gb, None, data.train, _changed_after(data.test, 0), settings, 50)
    assert a.details["params"] == b.details["params"]
    assert a.details["terms"] == b.details["terms"]
    np.testing.assert_array_equal(a.y, b.y)
    assert a.details["x0_window"] != b.details["x0_window"]
    assert [p["terms"] for p in a.details["path"]][-1] == []  # down to no term


@pytest.mark.e2e
def test_output_only_ksindyc_never_fits_the_grey_box(monkeypatch):
    """kSINDYc from the output alone: the grey box is never fitted (its fit raises
    here) and the row is scored; its observer reads the input only."""

    def broken(*args, **kwargs):
        raise AssertionError("the output-only kSINDYc read the grey box")

    monkeypatch.setattr("nlsysid.studies.cascaded_tanks.study.fit_greybox", broken)
    from nlsysid.studies.cascaded_tanks import output_only

    data = _simulated_benchmark(120)
    settings = study.StudySettings.quick(methods=("ksindyc_output",))
    res = study.run_study(data, settings)
    row = {r["method"]: r for r in res.rows}["ksindyc_output"]
    assert row["status"] in ("ok", "diverged"), row.get("details")
    assert res.greybox is None
    rec = output_only.observed_record(data.train, 50.0, 13)
    changed = output_only.observed_record(_changed_after(data.train, 0), 50.0, 13)
    np.testing.assert_array_equal(rec.x[:, 0], changed.x[:, 0])


def test_residual_breakdown_and_the_limits_text():
    from nlsysid.studies.cascaded_tanks.report import residual_breakdown

    y = np.array([1.0, 5.0, 10.0, 2.0, 5.0, 5.0])
    parts = residual_breakdown(y, y + np.array([0, 0, 1, 2, 0, 1]), 1, 3.0)
    assert [v["n"] for v in parts.values()] == [1, 1, 1, 3]
    assert parts["below the estimation record's levels"]["share"] == pytest.approx(
        4 / 6
    )
    assert sum(v["share"] for v in parts.values()) == pytest.approx(1.0)
    md = study.results_markdown(_fake_result())  # best 0.300 V: not at 0.18 V
    assert "not at the best published grey box's 0.18 V" in md
    assert "Not at 0.18 V. Where the best model's test error lies" in md
