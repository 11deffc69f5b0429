"""kSINDYc (paper §3.1, Algorithm 1, Table 3): library, known answers, sweep, robustness.

Noise-free simulated data throughout. The known-answer tests compare identified
coefficients with the ones the plant's parameters give, where the true right-hand side lies
in the key-term library (CSTR: exactly for the balance of A, to the ~0.1-0.2 % of the
cooling term ``qc (1 - exp(-hA/(qc rho_c Cp_c))) (Tcf - T) ≈ qc (Tcf - T)`` for the
energy balance; bioreactor and three-tank: exactly).
"""

from __future__ import annotations

import json
import pickle

import numpy as np
import pysindy as ps
import pytest
from sklearn.base import clone

import nlsysid
from nlsysid import protocols
from nlsysid.data import Trajectory, TrajectoryError
from nlsysid.identify.base import IdentificationError
from nlsysid.identify.ksindyc import KSINDYc
from nlsysid.identify.libraries import VOCABULARY, KeyTermLibrary, LibraryError
from nlsysid.metrics import evaluate
from nlsysid.signals import PRBS
from nlsysid.simulate import simulate_excitation

PAPER_PLANTS = nlsysid.plants.PAPER_PLANTS


def prbs_data(name: str, seed: int = 0, **plant_overrides):
    plant = nlsysid.plants.get(name, **plant_overrides)
    rng = np.random.default_rng(seed)
    data = simulate_excitation(plant, PRBS(), rng=rng)
    return plant, data, rng


def paper_split(data, rng):
    return protocols.get("paper").split(data, None, rng)


# ---------------------------------------------------------------------- true coefficients


def cstr_truth(p) -> list[dict[str, float]]:
    """Eqs. 36-37 in the library's terms (cooling: qc [1 - exp(-hA/..)] ≈ qc)."""
    c = p.rho_c * p.Cp_c / (p.rho * p.Cp * p.V)
    return [
        {"1": p.q / p.V * p.Caf, "Ca": -p.q / p.V, "Ca exp(-E/RT)": -p.k0},
        {
            "1": p.q / p.V * p.Tf,
            "T": -p.q / p.V,
            "qc": c * p.Tcf,
            "T qc": -c,
            "Ca exp(-E/RT)": p.minus_dH / (p.rho * p.Cp) * p.k0,
        },
    ]


def bioreactor_truth(p) -> list[dict[str, float]]:
    """Eqs. 43-46: dX/dt = mu_max X mu(S) - X D; dS/dt = -mu_max/Yxs X mu(S) + Sin D - S D."""
    return [
        {"X mu(S)": p.mu_max, "X D": -1.0},
        {"X mu(S)": -p.mu_max / p.Yxs, "D": p.Sin, "S D": -1.0},
    ]


def three_tank_truth(p) -> list[dict[str, float]]:
    return [
        {"q1": 1.0 / p.A1, "sqrt(h1-h2)": -p.c12},
        {"sqrt(h1-h2)": p.c12, "sqrt(h2-h3)": -p.c23},
        {"sqrt(h2-h3)": p.c23, "sqrt(h3)": -p.c3},
    ]


def assert_recovers(model, truth, rtol):
    """The active terms are exactly the true ones, each coefficient within rtol."""
    names = model.feature_names_
    for i, eq in enumerate(truth):
        active = {names[j] for j in np.flatnonzero(model.coef_[i])}
        assert active == set(eq), (
            f"equation {i}: active {sorted(active)}, true {sorted(eq)}"
        )
        for term, value in eq.items():
            got = model.coef_[i, names.index(term)]
            assert got == pytest.approx(value, rel=rtol), f"equation {i}, {term}"


# ---------------------------------------------------------------------- the library


@pytest.mark.parametrize("name", PAPER_PLANTS)
def test_library_follows_the_vocabulary(name):
    plant = nlsysid.plants.get(name)
    x = np.tile(np.asarray(plant.x0, float), (3, 1)) * np.array([[1.0], [0.99], [1.01]])
    x = x + 0.01 * plant.scale  # off the empty-tank / uniform start
    u = np.tile(np.asarray(plant.u_nom, float), (3, 1))
    lib = KeyTermLibrary(plant).fit_xu(x, u)
    n_x, n_u, n_k = plant.n_states, plant.n_inputs, sum(lib.key_sizes_)
    count = {
        "1": 1,
        "x": n_x,
        "u": n_u,
        "xx": n_x * (n_x + 1) // 2,
        "xx_cross": n_x * (n_x - 1) // 2,
        "x2": n_x,
        "xu": n_x * n_u,
        "uu": n_u * (n_u + 1) // 2,
        "k": n_k,
        "xk": n_x * n_k,
        "uk": n_u * n_k,
    }
    terms = set(plant.library_terms)
    expected = sum(count[c] for c in terms)
    if {"xx", "x2"} <= terms:
        expected -= n_x
    if {"xx", "xx_cross"} <= terms:
        expected -= n_x * (n_x - 1) // 2
    assert lib.n_output_features_ == expected
    theta = lib.evaluate(x, u)
    assert theta.shape == (3, expected) and np.all(np.isfinite(theta))
    assert len(set(lib.get_feature_names())) == expected  # readable and unique


def test_feature_names_are_readable():
    plant, data, _ = prbs_data("cstr")
    names = KeyTermLibrary(plant).fit_xu(data.x, data.u).get_feature_names()
    assert names[:4] == ["1", "Ca", "T", "qc"]
    assert {"Ca^2", "Ca T", "T qc", "exp(-E/RT)", "Ca exp(-E/RT)"} <= set(names)
    tank = nlsysid.plants.get("three_tank")
    x = np.array([[0.3, 0.2, 0.1]])
    names = KeyTermLibrary(tank).fit_xu(x, [[1e-6]]).get_feature_names()
    assert {"h1 h2", "h3 q1", "sqrt(h1-h2)"} <= set(names) and "h1^2" not in names
    col = nlsysid.plants.get("distillation")
    names = (
        KeyTermLibrary(col).fit_xu(np.full((1, 9), 0.5), [[2.7]]).get_feature_names()
    )
    assert {f"y{i}" for i in range(1, 10)} <= set(names) and "x1 x2" not in names
    bio = nlsysid.plants.get("bioreactor")
    names = KeyTermLibrary(bio).fit_xu([[1.5, 0.2]], [[0.3]]).get_feature_names()
    assert "X mu(S)" in names and "1" not in names


def test_library_is_a_pysindy_library():
    """Inside ps.SINDy: same columns and names as ours; pickles; clones."""
    plant, data, _ = prbs_data("bioreactor")
    lib = KeyTermLibrary(plant)
    model = ps.SINDy(feature_library=lib, optimizer=ps.STLSQ(threshold=0.01))
    model.fit(data.x, t=data.t, u=data.u, feature_names=["X", "S", "D"])
    ours = KeyTermLibrary(plant).fit_xu(data.x, data.u)
    assert model.get_feature_names() == ours.get_feature_names()
    xu = np.hstack([data.x, data.u])
    np.testing.assert_array_equal(
        np.asarray(lib.transform(xu)), ours.evaluate(data.x, data.u)
    )
    again = pickle.loads(pickle.dumps(lib))
    np.testing.assert_array_equal(
        np.asarray(again.transform(xu)), np.asarray(lib.transform(xu))
    )
    fresh = clone(lib)
    assert fresh.get_params()["plant"] == plant and not hasattr(fresh, "combos_")
    pickle.loads(
        pickle.dumps(model)
    )  # the whole pysindy model pickles with plain pickle


def test_library_rejects_bad_vocabulary():
    plant = nlsysid.plants.get("cstr")
    with pytest.raises(LibraryError, match="unknown library term"):
        KeyTermLibrary(plant, terms=("1", "x3")).fit_xu([[0.1, 440.0]], [[100.0]])
    bare = nlsysid.plants.get("test_first_order")
    with pytest.raises(LibraryError, match="need key terms"):
        KeyTermLibrary(bare, terms=("x", "uk"), key_terms=()).fit_xu([[0.1]], [[0.0]])
    assert set(plant.library_terms) <= set(VOCABULARY)


# ---------------------------------------------------------------------- known answers


def test_cstr_known_answer_fixed_lambda_exact_library():
    """hA = 2e6 makes the cooling factor 1 - exp(-20): the truth is exactly in the library."""
    plant, data, _ = prbs_data("cstr", hA=2.0e6)
    model = KSINDYc(plant=plant, threshold=1.0).fit(data)
    assert {r["stage"] for r in model.sweep_} == {"fixed"} and model.lambda_ == 1.0
    assert_recovers(model, cstr_truth(plant), rtol=1e-4)


def test_cstr_known_answer_through_the_sweep_paper_protocol():
    """Default CSTR, random 70 % training samples, λ from the sweep: within 1 %.

    The energy balance's cooling term is only ≈ qc (Tcf - T) (exp(-7) ≈ 9e-4 of it is not
    in the library), which costs about 0.8 % on its coefficients; the A balance is exact.
    """
    plant, data, rng = prbs_data("cstr")
    split = paper_split(data, rng)
    model = KSINDYc(plant=plant).fit(split.train, split.train_mask)
    assert_recovers(model, cstr_truth(plant), rtol=0.01)
    assert_recovers(model, cstr_truth(plant)[:1], rtol=1e-4)
    stages = {r["stage"] for r in model.sweep_}
    assert stages == {"coarse", "fine"}
    assert 0 < model.lambda_ <= 10


def test_bioreactor_known_answer():
    """Off the invariant manifold X + Yxs S = Yxs Sin (on it, Sin D - S D = X D / Yxs and
    the data cannot tell the two apart), the growth and washout terms are recovered."""
    plant = nlsysid.plants.get("bioreactor")
    data = simulate_excitation(
        plant, PRBS(), rng=np.random.default_rng(0), x0=(1.0, 0.5)
    )
    model = KSINDYc(plant=plant, threshold=0.2).fit(data)
    assert_recovers(model, bioreactor_truth(plant), rtol=1e-4)
    rng = np.random.default_rng(1)
    split = paper_split(data, rng)
    swept = KSINDYc(plant=plant).fit(split.train, split.train_mask)
    assert_recovers(swept, bioreactor_truth(plant), rtol=0.01)
    x_mu = swept.coef_[0, swept.feature_names_.index("X mu(S)")]
    assert x_mu == pytest.approx(plant.mu_max, rel=1e-3)  # the coefficient of X mu(S)


def test_three_tank_known_answer():
    plant, data, _ = prbs_data("three_tank")
    model = KSINDYc(plant=plant, threshold=1.0).fit(data)
    assert_recovers(model, three_tank_truth(plant), rtol=1e-3)


# ---------------------------------------------------------------------- every plant


@pytest.mark.parametrize("name", PAPER_PLANTS)
def test_every_paper_plant_under_prbs_paper_protocol(name):
    plant, data, rng = prbs_data(name)
    split = paper_split(data, rng)
    model = nlsysid.methods.get("ksindyc", plant=plant).fit(
        split.train, split.train_mask
    )
    sim = model.simulate(split.test)
    assert sim.meta["status"] == "ok"
    ev = evaluate(split.test.y, sim.y, split.test_mask, n_warmup=model.n_warmup_)
    assert np.isfinite(ev["rmse"]) and ev["nrmse"] < 0.05, ev
    assert model.n_warmup_ == 1
    assert 0 < model.complexity() <= model.coef_.size
    assert model.train_status_ == "ok" and np.isfinite(model.train_error_)


def test_a_user_plant_works_unchanged():
    """A plant outside the paper (the shared test plant, its own key term) works."""
    plant = nlsysid.plants.get("test_first_order")
    data = simulate_excitation(plant, PRBS(), rng=np.random.default_rng(3))
    model = KSINDYc(plant=plant, library_terms=("1", "x", "u", "k")).fit(data)
    sim = model.simulate(data)
    assert sim.meta["status"] == "ok"
    assert evaluate(data.y, sim.y, n_warmup=1)["nrmse"] < 1e-3


# ---------------------------------------------------------------------- divergence


@pytest.mark.timeout(120)
def test_divergent_model_is_a_result_not_an_exception():
    plant, data, rng = prbs_data("cstr")
    split = paper_split(data, rng)
    model = KSINDYc(plant=plant, threshold=2.0).fit(split.train, split.train_mask)
    j = model.feature_names_.index("T")
    model.coef_[1, j] = (
        50.0  # dT/dt gains + 50 T: blows up within a fraction of a minute
    )
    sim = model.simulate(split.test)
    assert sim.meta["status"] == "diverged" and sim.meta["message"]
    assert sim.y.shape == split.test.y.shape and np.all(np.isnan(sim.y))
    ev = evaluate(split.test.y, sim.y, split.test_mask, n_warmup=1)
    assert ev["rmse"] == np.inf and ev["fit_percent"] == -np.inf


@pytest.mark.timeout(120)
def test_noisy_short_record_with_tiny_lambda_returns():
    """An over-fitted model on a noisy record: whatever happens, it returns a status."""
    from nlsysid.noise import add_measurement_noise

    plant = nlsysid.plants.get("cstr")
    rng = np.random.default_rng(5)
    data = simulate_excitation(plant, PRBS(), rng=rng, horizon=1.0)
    noisy = add_measurement_noise(data, 10.0, rng)
    model = KSINDYc(plant=plant, threshold=1e-6, fd_order=2).fit(noisy)
    sim = model.simulate(noisy)
    assert sim.meta["status"] in ("ok", "diverged")
    if sim.meta["status"] == "diverged":
        assert evaluate(noisy.y, sim.y, n_warmup=1)["rmse"] == np.inf


# ---------------------------------------------------------------------- reproducibility


def test_same_seed_same_metrics_bit_for_bit():
    results = []
    for _ in range(2):
        plant, data, rng = prbs_data("bioreactor", seed=7)
        split = paper_split(data, rng)
        model = KSINDYc(plant=plant).fit(split.train, split.train_mask)
        sim = model.simulate(split.test)
        results.append(
            (
                model.coef_.copy(),
                evaluate(split.test.y, sim.y, split.test_mask, n_warmup=1),
            )
        )
    np.testing.assert_array_equal(results[0][0], results[1][0])
    assert results[0][1] == results[1][1]


# ---------------------------------------------------------------------- bad input


def test_no_states_is_an_identification_error():
    plant, data, _ = prbs_data("cstr")
    with pytest.raises(IdentificationError, match="states"):
        KSINDYc(plant=plant).fit(data.with_(x=None))


def test_missing_plant_is_an_identification_error():
    _, data, _ = prbs_data("cstr")
    with pytest.raises(IdentificationError, match="plant"):
        KSINDYc().fit(data)


def test_mismatched_lengths():
    plant, data, _ = prbs_data("cstr")
    with pytest.raises(IdentificationError, match="mismatched"):
        KSINDYc(plant=plant).fit(data, np.ones(data.n_samples - 3, bool))
    with pytest.raises(TrajectoryError, match="mismatched"):
        Trajectory(t=data.t, u=data.u, y=data.y, x=data.x[:-1])
    tank = nlsysid.plants.get("three_tank")  # 3 states; the CSTR record has 2
    with pytest.raises(IdentificationError, match="3 states"):
        KSINDYc(plant=tank).fit(data)


def test_nonfinite_data():
    plant, data, _ = prbs_data("cstr")
    x = data.x.copy()
    x[10, 1] = np.nan
    with pytest.raises(TrajectoryError, match="NaN"):
        data.with_(x=x)
    bad = data.with_(x=x, allow_nonfinite=True)
    with pytest.raises(IdentificationError, match="NaN or inf"):
        KSINDYc(plant=plant).fit(bad)
    x[10, 1] = np.inf
    with pytest.raises(IdentificationError, match="NaN or inf"):
        KSINDYc(plant=plant).fit(data.with_(x=x, allow_nonfinite=True))


def test_fewer_training_samples_than_library_terms():
    plant, data, _ = prbs_data("cstr")
    mask = np.zeros(data.n_samples, bool)
    mask[:10] = True  # 10 samples (and fewer derivatives) for 12 library columns
    with pytest.raises(
        IdentificationError, match="fewer training samples than parameters"
    ):
        KSINDYc(plant=plant).fit(data, mask)


def test_bad_hyperparameters():
    plant, data, _ = prbs_data("cstr")
    with pytest.raises(IdentificationError, match="differentiation"):
        KSINDYc(plant=plant, differentiation="spline").fit(data)
    with pytest.raises(IdentificationError, match="lambda_min"):
        KSINDYc(plant=plant, lambda_min=0.0).fit(data)
    with pytest.raises(IdentificationError, match="library_terms must be"):
        KSINDYc(plant=plant, library_terms=("1", "cubic")).fit(data)


@pytest.mark.parametrize(
    "key, bad",
    [
        ("library_terms", "xu"),  # a string, not a list of codes
        ("library_terms", ()),
        ("key_terms", ["foo"]),
        ("drop_endpoints", "yes"),
        ("drop_endpoints", 1),
        ("n_coarse", 1),
        ("n_fine", -1),
        ("threshold", -1.0),
        ("max_seconds", 0),
        ("plant", "cstr"),
    ],
)
def test_each_hyperparameter_is_checked_before_any_data(key, bad):
    with pytest.raises(IdentificationError, match=rf"^ksindyc: {key} must be"):
        KSINDYc(**{key: bad}).check_params()


def test_lambda_range_is_checked_for_the_sweep_only():
    """lambda_min < lambda_max ties two settings: checked only when λ is swept."""
    with pytest.raises(IdentificationError, match="lambda_min < lambda_max"):
        KSINDYc(lambda_min=1.0, lambda_max=0.5).check_params()
    KSINDYc(threshold=0.1, lambda_min=1.0, lambda_max=0.5).check_params()
    KSINDYc(n_coarse=11.0, n_fine=8.0, key_terms=()).check_params()  # as YAML may give


# ---------------------------------------------------------------------- reporting, API


def test_summary_and_equations_are_readable_in_physical_units():
    plant, data, _ = prbs_data("cstr", hA=2.0e6)
    model = KSINDYc(plant=plant, n_coarse=5, n_fine=2).fit(data)
    s = model.summary()
    json.dumps(s)  # JSON-serialisable (MLflow artifact)
    assert (
        s["method"] == "ksindyc"
        and s["plant"] == "cstr"
        and s["lambda"] == model.lambda_
    )
    # drop_endpoints="auto": a coarse sweep per derivative variant, one fine sweep
    stages = [(r["segment_ends"], r["stage"]) for r in s["sweep"]]
    assert stages[:10] == [("dropped", "coarse")] * 5 + [("kept", "coarse")] * 5
    assert [st for _, st in stages[10:]] == ["fine"] * 2
    assert s["segment_ends"] == model.segment_ends_ in ("dropped", "kept")
    assert s["n_active"] == model.complexity() == np.count_nonzero(model.coef_)
    ca, temp = s["equations"]
    assert ca.startswith("dCa/dt = 1 - 1 Ca - 7.2") and "Ca exp(-E/RT)" in ca
    assert temp.startswith("dT/dt = 350") and "T qc" in temp
    table = model.sweep_table()
    assert "coarse" in table and "*" in table


def test_one_step_derivative_and_pysindy_export_agree():
    plant, data, _ = prbs_data("bioreactor")
    model = KSINDYc(plant=plant, threshold=1.0).fit(data)
    ours = model.predict_derivative(data.x, data.u)
    theirs = model.to_pysindy(data).predict(data.x, u=data.u)
    np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=1e-15)


def test_simulate_from_outputs_needs_every_state():
    plant, data, _ = prbs_data("cstr")
    model = KSINDYc(plant=plant, threshold=2.0).fit(data)
    with pytest.raises(IdentificationError, match="initial state"):
        model.simulate(data.with_(x=None))


# ---------------------------------------------------------------------- selection window


class _SpyKSINDYc(KSINDYc):
    """Records the length of every λ-sweep free run (those integrated in pieces)."""

    def _integrate(self, coef, t, u, x0, rtol=None, on_chunk=None):
        if on_chunk is not None:
            self.sweep_lengths_.append(t.size)
        return super()._integrate(coef, t, u, x0, rtol, on_chunk)

    def _fit(self, trajectory, mask):
        self.sweep_lengths_ = []
        super()._fit(trajectory, mask)


def test_select_samples_caps_the_sweep_free_runs_not_the_regression():
    """The λ sweep scores candidates over at most ``select_samples`` samples; the
    regression (hence the coefficients at a fixed λ) uses the whole record."""
    plant, data, _ = prbs_data("cstr", hA=2.0e6)
    n = data.t.size
    window = _SpyKSINDYc(plant=plant, select_samples=300).fit(data)
    whole = _SpyKSINDYc(plant=plant, select_samples=None).fit(data)
    assert window.sweep_lengths_ and set(window.sweep_lengths_) == {300}
    assert set(whole.sweep_lengths_) == {n}
    assert_recovers(window, cstr_truth(plant), rtol=1e-4)

    fixed_w = KSINDYc(plant=plant, threshold=1.0, select_samples=300).fit(data)
    fixed_all = KSINDYc(plant=plant, threshold=1.0, select_samples=None).fit(data)
    np.testing.assert_array_equal(fixed_w.coef_, fixed_all.coef_)
    assert fixed_w.train_error_ != fixed_all.train_error_  # scored on other samples
    # a window longer than the record is the whole record
    longer = KSINDYc(plant=plant, threshold=1.0, select_samples=10 * n).fit(data)
    assert longer.train_error_ == fixed_all.train_error_


@pytest.mark.parametrize("bad", [0, 1, 2.5, True, "all"])
def test_select_samples_must_be_none_or_an_int_of_at_least_two(bad):
    plant, data, _ = prbs_data("cstr")
    with pytest.raises(IdentificationError, match="select_samples"):
        KSINDYc(plant=plant, select_samples=bad).fit(data)
