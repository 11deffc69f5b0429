"""kSINDYc/SINDYc on noisy records (issue 22): weak form, noise level, refinement,
undefined terms, the empty model."""

from __future__ import annotations

import numpy as np
import pytest

import nlsysid
from nlsysid.data import Trajectory
from nlsysid.identify.sindy import refine as refine_mod
from nlsysid.identify.sindy.base import EmptyModelWarning, UndefinedTermsWarning
from nlsysid.identify.sindy.elimination import elimination_order, reduced_step
from nlsysid.identify.sindy.noise_level import CLEAN_SNR_DB, is_noisy, snr_db
from nlsysid.identify.sindy.refine import refine_output_error
from nlsysid.identify.sindy.selection import SelectionWindow, choose
from nlsysid.identify.sindy.smoothing import choose_window, smooth_segments
from nlsysid.identify.sindy.stability import check_starts, is_stable
from nlsysid.identify.sindy.weak import weak_rows
from nlsysid.noise import add_measurement_noise
from nlsysid.signals import PRBS
from nlsysid.simulate import simulate_excitation


@pytest.fixture(scope="module")
def tank_records() -> dict[str, Trajectory]:
    plant = nlsysid.plants.get("three_tank")
    clean = simulate_excitation(plant, PRBS(), rng=np.random.default_rng(0))
    noisy = add_measurement_noise(clean, 30.0, np.random.default_rng(1))
    return {"clean": clean, "noisy": noisy}


def test_weak_rows_integrate_exactly_on_a_smooth_arc() -> None:
    # -∫ φ' x dt = ∫ φ dx/dt dt for x = sin t, windows across the input switch included
    t = np.linspace(0.0, 10.0, 1001)
    u = (t > 5.0).astype(float)[:, None]
    rows = weak_rows(t, u, np.ones(t.size, bool), 101)
    lhs = rows.slope @ np.sin(t[rows.x_nodes])
    rhs = rows.value @ np.cos(t[rows.nodes])
    assert rows.n_rows == 100
    assert np.max(np.abs(lhs - rhs)) < 1e-5  # quadrature error only
    assert set(np.unique(rows.groups)) == {0, 1}
    # each interval's right end is read under the interval's (left node's) input
    n = rows.x_nodes.size
    np.testing.assert_array_equal(rows.u_index[n:], rows.x_nodes[:-1])
    np.testing.assert_array_equal(rows.nodes[n:], rows.x_nodes[1:])


def test_weak_rows_use_training_samples_only() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    u = np.zeros((t.size, 1))
    mask = np.random.default_rng(0).random(t.size) < 0.7
    rows = weak_rows(t, u, mask, 51)
    assert np.all(mask[rows.nodes]) and np.all(mask[rows.x_nodes])
    lhs = rows.slope @ np.sin(t[rows.x_nodes])
    rhs = rows.value @ np.cos(t[rows.nodes])
    # the random sub-grid's ragged spacing makes the trapezoid rule low order
    assert np.max(np.abs(lhs - rhs)) < 5e-2


def test_weak_form_recovers_the_three_tank_on_clean_data(tank_records) -> None:
    plant = nlsysid.plants.get("three_tank")
    data = tank_records["clean"]
    weak = nlsysid.methods.get("ksindyc", plant=plant, differentiation="weak").fit(data)
    fd = nlsysid.methods.get("ksindyc", plant=plant, differentiation="fd").fit(data)
    np.testing.assert_array_equal(weak.coef_ != 0, fd.coef_ != 0)
    assert weak.complexity() == 6  # the true right-hand side (Eqs. 32-34)
    on = fd.coef_ != 0
    np.testing.assert_allclose(weak.coef_[on], fd.coef_[on], rtol=2e-3)


def test_noise_level_is_estimated_from_the_record(tank_records) -> None:
    clean, noisy = tank_records["clean"], tank_records["noisy"]
    assert np.all(snr_db(clean.x, clean.u) > CLEAN_SNR_DB)
    assert not is_noisy(clean.x, clean.u)
    est = snr_db(noisy.x, noisy.u)
    assert np.all(np.abs(est - 30.0) < 1.5)
    assert is_noisy(noisy.x, noisy.u)


def test_auto_is_finite_differences_on_clean_data(tank_records) -> None:
    plant = nlsysid.plants.get("three_tank")
    data = tank_records["clean"]
    auto = nlsysid.methods.get("ksindyc", plant=plant, n_coarse=5, n_fine=2).fit(data)
    fd = nlsysid.methods.get(
        "ksindyc", plant=plant, n_coarse=5, n_fine=2, differentiation="fd", refine=False
    ).fit(data)
    assert auto.differentiation_ == "fd"
    assert auto.refined_ == []
    np.testing.assert_array_equal(auto.coef_, fd.coef_)


def test_smoothing_window_grows_with_the_noise(tank_records) -> None:
    noisy = tank_records["noisy"]
    mask = np.ones(noisy.n_samples, bool)
    sd = np.std(noisy.x - tank_records["clean"].x, axis=0)
    w = choose_window(noisy.x, noisy.u, mask, sd)
    assert w > 5
    sm = smooth_segments(noisy.x, noisy.u, mask, w)
    err_raw = np.std(noisy.x - tank_records["clean"].x, axis=0)
    err_sm = np.std(sm - tank_records["clean"].x, axis=0)
    assert np.all(err_sm < 0.7 * err_raw)


def test_refinement_lowers_the_free_run_error_on_a_noisy_record(tank_records) -> None:
    plant = nlsysid.plants.get("three_tank")
    clean, noisy = tank_records["clean"], tank_records["noisy"]
    truth = nlsysid.methods.get("ksindyc", plant=plant, n_coarse=5, n_fine=2).fit(clean)
    est = nlsysid.methods.get(
        "ksindyc",
        plant=plant,
        differentiation="weak",
        refine=False,
        n_coarse=3,
        n_fine=0,
    ).fit(noisy)
    # the true support with coefficients 10 % off: the refinement must pull them back
    coef = truth.coef_ * (
        1 + 0.1 * np.random.default_rng(2).standard_normal(truth.coef_.shape)
    )
    short = slice(0, 600)
    mask = np.zeros(noisy.n_samples, bool)
    mask[short] = True
    window = est._prepare_free_runs(noisy.t, noisy.x, noisy.u, mask)
    out = refine_output_error(
        est._rhs(coef), window, bound=est.bound_, x_scale=est.x_scale_, max_nfev=15
    )
    assert out.status == "ok"
    assert out.error < 0.5 * out.start_error
    on = truth.coef_ != 0
    start_gap = np.max(np.abs(coef[on] / truth.coef_[on] - 1))
    active = np.flatnonzero(np.any(coef != 0, axis=0))
    full = np.zeros_like(coef)
    full[:, active] = out.coef
    assert np.max(np.abs(full[on] / truth.coef_[on] - 1)) < 0.5 * start_gap


def test_empty_model_is_not_chosen_over_a_better_one() -> None:
    sweep = [
        {"n_active": 0, "lambda": 10.0, "train_error": 1.0, "status": "ok"},
        {"n_active": 3, "lambda": 1.0, "train_error": 0.999, "status": "ok"},
        {"n_active": 5, "lambda": 0.1, "train_error": 0.998, "status": "ok"},
    ]
    # within the parsimony slack the empty model would be the sparsest
    assert choose(sweep, parsimony=0.01)["n_active"] == 3
    only_worse = [
        {"n_active": 0, "lambda": 10.0, "train_error": 1.0, "status": "ok"},
        {"n_active": 3, "lambda": 1.0, "train_error": 2.0, "status": "ok"},
    ]
    assert choose(only_worse, parsimony=0.01)["n_active"] == 0


def test_empty_model_warns_and_is_flagged() -> None:
    plant = nlsysid.plants.get("three_tank")
    data = simulate_excitation(plant, PRBS(), rng=np.random.default_rng(0))
    est = nlsysid.methods.get(
        "ksindyc", plant=plant, threshold=1e6, differentiation="fd"
    )
    with pytest.warns(EmptyModelWarning, match="empty"):
        est.fit(data)
    assert est.empty_model_ and est.complexity() == 0
    assert est.summary()["empty_model"] is True


def _log_state(x, u, plant):  # a key term undefined for x <= 0
    return np.log(x[:, 0])


def test_undefined_terms_on_noisy_states_use_the_smoothed_states() -> None:
    from nlsysid.plants import KeyTerm

    plant = nlsysid.plants.get("three_tank")
    clean = simulate_excitation(plant, PRBS(), rng=np.random.default_rng(0))
    # heavy noise on a record that starts at empty tanks: log(h1) of noisy h1 < 0
    noisy = add_measurement_noise(clean, 20.0, np.random.default_rng(3))
    assert np.any(noisy.x[:, 0] <= 0)
    kt = (KeyTerm("log(h1)", _log_state),)
    est = nlsysid.methods.get(
        "ksindyc",
        plant=plant,
        key_terms=kt,
        library_terms=("1", "x", "u", "k"),
        differentiation="weak",
        refine=False,
        n_coarse=3,
        n_fine=0,
    )
    with pytest.warns(UndefinedTermsWarning, match=r"log\(h1\)"):
        est.fit(noisy)
    assert np.all(np.isfinite(est.coef_))


def test_auto_settings_follow_the_estimated_noise(tank_records) -> None:
    plant = nlsysid.plants.get("three_tank")
    kw = {"refine": False, "n_coarse": 3, "n_fine": 0}
    noisy = nlsysid.methods.get("ksindyc", plant=plant, **kw).fit(tank_records["noisy"])
    assert noisy.noisy_
    assert (noisy.differentiation_, noisy.alpha_) == ("smoothed_fd", 0.05)
    assert noisy.summary()["differentiation_used"] == "smoothed_fd"
    clean = nlsysid.methods.get("ksindyc", plant=plant, **kw).fit(tank_records["clean"])
    assert (clean.differentiation_, clean.alpha_) == ("fd", 1e-12)


def test_elimination_predicts_a_linear_model_exactly() -> None:
    # residuals r(q) = A q - b are linear: the Gauss-Newton model is exact, so the
    # greedy order, the predicted rise of the sum of squares and the re-optimised step
    # must equal least squares on the reduced columns
    rng = np.random.default_rng(0)
    a_mat = rng.standard_normal((200, 5))
    a_mat[:, 3] = a_mat[:, 0] + 0.3 * rng.standard_normal(200)  # a correlated column
    q_true = np.array([1.0, -2.0, 0.5, 0.0, 0.02])
    b = a_mat @ q_true + 0.01 * rng.standard_normal(200)
    q_hat = np.linalg.lstsq(a_mat, b, rcond=None)[0]
    sse0 = float(np.sum((a_mat @ q_hat - b) ** 2))
    order, delta = elimination_order(a_mat, q_hat, np.zeros(5), 5, max_sse=1.0)
    assert order[:2] == [3, 4]  # the two terms that are not in the model
    assert len(order) == 2  # removing any true term costs far more than 1
    keep = [0, 1, 2]
    q_red = np.linalg.lstsq(a_mat[:, keep], b, rcond=None)[0]
    sse_red = float(np.sum((a_mat[:, keep] @ q_red - b) ** 2))
    assert delta[-1] == pytest.approx(sse_red - sse0, rel=1e-8)
    step = reduced_step(a_mat, q_hat, np.zeros(5), order)
    assert np.allclose((q_hat + step)[keep], q_red, atol=1e-10)
    assert np.allclose((q_hat + step)[order], 0.0, atol=1e-10)


def test_elimination_keeps_the_initial_states() -> None:
    # parameters past n_coef (the initial states) are never offered for removal
    rng = np.random.default_rng(1)
    jac = rng.standard_normal((50, 4))
    order, _ = elimination_order(jac, np.ones(4), np.zeros(2), 2, max_sse=np.inf)
    assert sorted(order) == [0, 1]


def _cand(n: int, err: float, status: str = "ok", lam: float = 0.1) -> dict:
    coef = np.zeros((2, 40))
    coef.flat[:n] = 1.0
    return {"n_active": n, "err": err, "status": status, "lambda": lam, "coef": coef}


def test_sparsity_pool_takes_the_best_candidate_of_each_sparser_size() -> None:
    distinct = [
        _cand(0, 0.9),  # the empty model: never refined
        _cand(3, 0.5, "pruned"),
        _cand(3, 0.6),  # a completed free run ranks before a pruned one
        _cand(5, np.inf, "diverged"),  # no start that simulates
        _cand(7, 0.2),
        _cand(7, 0.1),
        _cand(12, 0.05),  # the sweep's choice and denser: refined already or never
        _cand(20, 0.04),
    ]
    pool = refine_mod._by_size(distinct, denser_than=12)
    assert [(c["n_active"], c["err"]) for c in pool] == [(3, 0.6), (7, 0.1)]
    # past the refinement's parameter cap a support is left out
    assert refine_mod._by_size([_cand(79, 0.1)], denser_than=100) == []


def _fake_refinement(monkeypatch, refined_error: dict[int, float]) -> list[int]:
    """``_refine_one`` replaced by a table of refined errors per support size."""
    calls: list[int] = []

    def fake(est, c, window):
        calls.append(c["n_active"])
        n = c["n_active"]
        record = {
            "lambda": c["lambda"],
            "segment_ends": "dropped",
            "n_active": n,
            "train_error": refined_error[n],
            "status": "ok",
        }
        return record, c["coef"], None

    monkeypatch.setattr(refine_mod, "_refine_one", fake)
    return calls


class _Est:
    parsimony = 0.01


@pytest.mark.parametrize("budget", [1, 2, 10])
def test_sparsity_search_bisects_to_the_sparsest_size_within_the_slack(
    monkeypatch, budget
) -> None:
    # refined errors: sizes >= 9 reach the floor (0.031), sparser ones do not
    err = {2: 0.4, 4: 0.3, 6: 0.2, 8: 0.05, 9: 0.0312, 10: 0.0311, 11: 0.031, 12: 0.031}
    calls = _fake_refinement(monkeypatch, err)
    sizes = [_cand(n, 1.0, "pruned") for n in sorted(err) if n < 12]
    done = (
        [{"n_active": 12, "train_error": 0.031, "status": "ok", "lambda": 0.1}],
        [],
        [],
    )
    refine_mod._search_sparsity(_Est(), sizes, None, done, budget)
    assert len(calls) <= budget
    if budget >= 3:  # log2(7 sizes) rounded up
        assert len(calls) == 3
        assert choose(done[0], _Est.parsimony)["n_active"] == 9
    assert all(n < 12 for n in calls)


@pytest.mark.slow
def test_sparsity_pool_refines_sparser_models_within_its_count(tank_records) -> None:
    plant = nlsysid.plants.get("three_tank")
    kw = {
        "n_coarse": 5,
        "n_fine": 0,
        "refine": True,
        "refine_nfev": 2,
        "select_samples": 400,
    }
    est = nlsysid.methods.get(
        "ksindyc", plant=plant, refine_pool="sparsity", n_refine=3, **kw
    ).fit(tank_records["noisy"])
    recs = est.refined_
    assert 1 <= len(recs) <= 3
    assert all(r["refinement"] == "sparsity" for r in recs[1:])
    assert all(r["n_active"] < recs[0]["n_active"] for r in recs[1:])
    chosen = [r for r in recs if r["chosen"]]
    assert len(chosen) == 1 and chosen[0]["n_active"] == int(
        np.count_nonzero(est.coef_)
    )
    # a count of one refines the sweep's choice alone: the "best" pool's result
    one = nlsysid.methods.get(
        "ksindyc", plant=plant, refine_pool="sparsity", n_refine=1, **kw
    ).fit(tank_records["noisy"])
    best = nlsysid.methods.get(
        "ksindyc", plant=plant, refine_pool="best", n_refine=1, **kw
    ).fit(tank_records["noisy"])
    np.testing.assert_array_equal(one.coef_, best.coef_)


class _LinearEst:
    """``_integrate`` of ``dx/dt = coef x`` (closed form, diagonal), failing past 1e3."""

    rtol = 1e-8

    def _integrate(self, coef, t, u, x0, rtol=None):
        x = x0[None, :] * np.exp(np.outer(t - t[0], np.diag(coef)))
        ok = bool(np.all(np.abs(x) < 1e3))
        return x, "ok" if ok else "diverged", ""


def _window(n: int = 200) -> SelectionWindow:
    t = np.arange(n) * 0.1
    u = np.repeat(np.arange(n // 20) % 2, 20).astype(float)[:, None]
    x = np.column_stack([np.sin(t), 0.5 + 0.1 * np.cos(t)])
    mask = np.ones(n, bool)
    mask[0] = False
    return SelectionWindow(t=t, u=u, x0=x[0], mask=mask, x=x, sd=x.std(0), cols=[0, 1])


def test_stability_starts_are_training_switches_and_boxed_states() -> None:
    w = _window()
    starts = check_starts(w, 8, seed=3)
    assert len(starts) == 8
    shifted = [k for k, _ in starts[:4]]
    assert all(k > 0 and w.u[k, 0] != w.u[k - 1, 0] for k in shifted)
    for k, x0 in starts[:4]:
        np.testing.assert_array_equal(x0, w.x[k])
    lo, hi = w.x[w.mask].min(0), w.x[w.mask].max(0)
    for k, x0 in starts[4:]:
        assert k == 0 and np.all((x0 >= lo) & (x0 <= hi))
    np.testing.assert_array_equal(starts[5][1], check_starts(w, 8, seed=3)[5][1])


def test_stability_check_fails_a_model_that_grows_from_other_states() -> None:
    w = _window()
    starts = check_starts(w, 4, seed=0)
    est = _LinearEst()
    assert is_stable(est, np.diag([-1.0, -0.5]), w, starts)
    # grows e^(0.4 t): bounded from the record's start over 20 s ... not from the others
    assert not is_stable(est, np.diag([-1.0, 0.4]), w, starts)
    assert is_stable(est, np.zeros((2, 2)), w, [])  # the empty model needs no run


def _stability_pool(monkeypatch, err: dict[int, float], unstable: set[int]):
    """Refinement and check faked: support size -> refined error; sizes that fail."""
    calls = _fake_refinement(monkeypatch, err)
    # a _cand's coefficients sum to its size
    monkeypatch.setattr(
        refine_mod, "is_stable", lambda est, coef, w, s: coef.sum() not in unstable
    )
    monkeypatch.setattr(refine_mod, "check_starts", lambda w, n, seed: [])
    ranked = [_cand(n, e, lam=1.0 / (n + 1)) for n, e in err.items()]
    for c in ranked:
        c["segment_ends"] = "dropped"
    record, coef, _ = refine_mod._refine_one(None, ranked[0], None)
    return calls, ranked, ([record], [coef], [None])


class _StableEst(_Est):
    stability_starts, random_state = 8, 0


def test_unstable_choice_is_passed_over_for_the_next_refined_model(
    monkeypatch,
) -> None:
    calls, ranked, pool = _stability_pool(monkeypatch, {12: 0.031, 9: 0.0312}, {12})
    best = refine_mod._stable_choice(_StableEst(), ranked, pool, None)
    assert best["n_active"] == 9 and pool[0][0]["status"] == "unstable"
    assert calls == [12, 9]


def test_when_nothing_refined_is_stable_the_first_stable_candidate_is_taken(
    monkeypatch,
) -> None:
    err = {12: 0.031, 9: 0.0312, 7: 0.05, 5: 0.2, 3: 0.3, 0: 0.9}
    calls, ranked, pool = _stability_pool(monkeypatch, err, {12, 9, 7, 5, 3})
    best = refine_mod._stable_choice(_StableEst(), ranked, pool, None)
    assert calls == [12, 9, 7, 5]  # the choice, then _STABILITY_TRIES more
    assert best["n_active"] == 0 and best["refinement"] == "none (stability check)"
    # nothing passes at all: the rule's choice stands, marked
    calls, ranked, pool = _stability_pool(monkeypatch, {12: 0.031}, {12})
    best = refine_mod._stable_choice(_StableEst(), ranked, pool, None)
    assert best["n_active"] == 12 and best["status"] == "unstable"
