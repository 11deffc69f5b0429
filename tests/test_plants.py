"""The plants: the plant contract, steady states and eigenvalues of plants.md, Jacobians.

Registry-wide tests are parametrized over ``nlsysid.plants.names()``, so a new plant (or a
test plant another module registers) is covered without edits.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
import pickle
import warnings
from dataclasses import dataclass
from typing import Any, ClassVar

import hypothesis.extra.numpy as hnp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from nlsysid import plants
from nlsysid.identify.sensitivity import REL_STEP
from nlsysid.plants import (
    PAPER_PLANTS,
    InputRangeError,
    InputRangeWarning,
    PlantConfigError,
)
from nlsysid.plants.base import PROVENANCES
from nlsysid.plants.heat_exchanger import LMTD_EPS
from nlsysid.simulate import simulate, time_grid
from tests.mimo_plants import ToyMIMO

ALL = plants.names()

# ---------------------------------------------------------------------------- helpers


@functools.cache
def operating_point(name: str) -> tuple[np.ndarray, np.ndarray]:
    """``(x_op, u_op)``: the steady state under the nominal input (default parameters)."""
    p = plants.get(name)
    u = np.asarray(p.u_nom, dtype=float)
    return p.steady_state(u), u


def u_scale(p: plants.Plant) -> np.ndarray:
    """Typical size of each input's change: its PRBS span (else its nominal magnitude)."""
    return np.array(
        [
            max(hi - lo, abs(p.u_nom[j]), 1e-300)
            for j, (lo, hi) in enumerate(map(p.prbs_range_of, range(p.n_inputs)))
        ]
    )


def admissible(p: plants.Plant, x: np.ndarray) -> bool:
    """A state inside the model's physical domain, clear of its non-smooth points."""
    name = p.name
    if name == "three_tank":  # levels positive and ordered (clear of the root's kink)
        h1, h2, h3 = x
        return h3 > 1e-3 and h2 - h3 > 1e-3 and h1 - h2 > 1e-3
    if name == "heat_exchanger":  # no temperature cross, clear of the LMTD limit band
        a, b = x[1] - p.Tci, p.Tpi - x[0]
        return a > 0.5 and b > 0.5 and abs(a / b - 1.0) > 100 * LMTD_EPS
    if name in ("distillation", "distillation_lv"):
        return bool(np.all((x > 1e-3) & (x < 1 - 1e-3)))
    if name in ("cstr", "bioreactor"):
        return bool(np.all(x > 1e-6))
    try:  # any other plant: its own domain check, finite model
        p.check_state(x)
        u = np.asarray(p.u_nom, dtype=float)
        a, b = p.jacobian(x, u)
        return bool(np.all(np.isfinite(p.rhs(0.0, x, u))) and np.all(np.isfinite(a)))
    except (ValueError, ArithmeticError):
        return False


def assert_rowwise_close(
    m: np.ndarray, m_ref: np.ndarray, scale: np.ndarray, rel: float, what: str
) -> None:
    """``|m - m_ref| <= rel |scale| + 1e-8 (largest |scale| of the row)`` entry by entry
    (``m`` finite); ``what`` opens the failure message."""
    assert np.all(np.isfinite(m)), (what, m)
    row = np.abs(scale).max(axis=1, keepdims=True)
    row = np.maximum(row, 1e-12 * max(float(np.abs(scale).max()), 1e-300))
    err = np.abs(m - m_ref)
    allowed = rel * np.abs(scale) + 1e-8 * row
    assert np.all(err <= allowed), (
        f"{what}:\nerror / allowed per entry\n{err / allowed}"
    )


def assert_jacobian_matches(p: plants.Plant, x: np.ndarray, u: np.ndarray) -> None:
    """Analytic vs central-difference Jacobian: every entry to 1e-5 relative.

    Columns are scaled by the state (input) scale, so that entry ``ij`` is the change of
    ``f_i`` for a typical change of ``x_j``; an entry that is tiny beside the largest of its
    row (cancellation, e.g. ``mu - D`` at a steady state) is held to 1e-8 of that largest.
    """
    a, b = p.jacobian(x, u)
    a_fd, b_fd = p.jacobian_fd(x, u)
    assert a.shape == (p.n_states, p.n_states) and b.shape == (p.n_states, p.n_inputs)
    m = np.hstack([a * p.scale[None, :], b * u_scale(p)[None, :]])
    m_fd = np.hstack([a_fd * p.scale[None, :], b_fd * u_scale(p)[None, :]])
    assert_rowwise_close(
        m,
        m_fd,
        m,
        1e-5,
        f"{p.name}: analytic Jacobian differs from central differences at x={x}, u={u}",
    )


# ---------------------------------------------------------------------------- contract


@pytest.mark.parametrize("name", ALL)
def test_names_units_and_operating_data(name):
    p = plants.get(name)
    assert p.name == name
    assert len(p.state_names) == len(p.state_units) == p.n_states >= 1
    assert len(p.input_names) == len(p.input_units) == p.n_inputs >= 1
    assert len(set(p.state_names)) == p.n_states
    assert p.n_outputs >= 1
    assert all(0 <= i < p.n_states for i in p.output_states)
    assert p.output_names == tuple(p.state_names[i] for i in p.output_states)
    assert isinstance(p.time_unit, str) and p.time_unit
    assert len(p.x0) == p.n_states
    assert len(p.u_init) == len(p.u_nom) == p.n_inputs
    for j in range(p.n_inputs):
        lo, hi = p.prbs_range_of(j)
        assert lo < hi and p.prbs_period_of(j) > 0
    assert 0 < p.dt <= p.horizon
    assert p.scale.shape == (p.n_states,) and np.all(p.scale > 0)
    if p.state_scale:
        assert len(p.state_scale) == p.n_states
    # the operating data are admissible inputs (warnings allowed, errors not), also
    # jointly: every corner of the PRBS range, u_init and u_nom
    for j in range(p.n_inputs):
        lo, hi = p.input_bounds_of(j)
        for u in (*p.prbs_range_of(j), p.u_init[j], p.u_nom[j]):
            assert lo <= u <= hi
    corners = itertools.product(*map(p.prbs_range_of, range(p.n_inputs)))
    p.check_input(np.array([*corners, p.u_init, p.u_nom]))


@pytest.mark.parametrize("name", ALL)
def test_every_parameter_has_unit_and_provenance(name):
    p = plants.get(name)
    info = p.param_info()
    assert info, f"{name} declares no physical parameters"
    assert set(info) == set(p.params)
    for pname, meta in info.items():
        assert isinstance(meta["unit"], str) and meta["unit"], pname
        assert meta["provenance"] in PROVENANCES, pname
        lo, hi = meta["bounds"]
        assert lo < p.params[pname] < hi, pname
        assert math.isfinite(p.params[pname]), pname


@pytest.mark.parametrize("name", ALL)
def test_greybox_params_are_parameters(name):
    p = plants.get(name)
    assert set(p.greybox_params) <= set(p.params), set(p.greybox_params) - set(p.params)
    assert len(set(p.greybox_params)) == len(p.greybox_params)


@pytest.mark.parametrize("name", ALL)
def test_key_terms_finite_at_operating_point(name):
    p = plants.get(name)
    x_op, u_op = operating_point(name)
    n = 4
    # the operating point and three nearby states (time-first, N = 4)
    x = x_op[None, :] * (1.0 + np.array([0.0, 0.01, -0.01, 0.02]))[:, None]
    u = np.repeat(u_op[None, :], n, axis=0)
    for term in p.key_terms:
        v = term(x, u, p)
        assert v.ndim == 2 and v.shape[0] == n, (term.name, v.shape)
        assert np.all(np.isfinite(v)), term.name
        labels = term.labels(v.shape[1])
        assert len(labels) == v.shape[1] and len(set(labels)) == len(labels)
        pickle.loads(pickle.dumps(term))  # module-level functions only


#: plants whose key terms have single-point twins (``KeyTerm.point``)
TWINNED = [n for n in ALL if any(t.point is not None for t in plants.get(n).key_terms)]


def test_the_three_tank_key_terms_have_their_twins():
    # the ones the kSINDYc free runs call; the other plants' terms need np.exp / np.log,
    # which math's versions may not match bit for bit
    assert TWINNED == ["three_tank"]
    assert all(t.point is not None for t in plants.get("three_tank").key_terms)


def _twin_points(name: str) -> list[np.ndarray]:
    """States around the operating point, near zero, and on the three-tank's linear
    piece's edges (differences of 0, -0, +-DELTA and their neighbours)."""
    from nlsysid.plants.three_tank import DELTA

    x_op, _ = operating_point(name)
    rng = np.random.default_rng(7)
    scale = np.maximum(np.abs(x_op), 1e-3)
    xs = [x_op, np.zeros_like(x_op), -np.zeros_like(x_op)]
    xs += [x_op + scale * rng.uniform(-1, 1, x_op.size) for _ in range(200)]
    xs += [x_op + 1e-7 * rng.standard_normal(x_op.size) for _ in range(50)]
    xs += [1e-7 * rng.standard_normal(x_op.size) for _ in range(50)]  # near zero
    edges = [0.0, -0.0, DELTA, -DELTA]
    edges += [np.nextafter(e, s) for e in (DELTA, -DELTA) for s in (0.0, 2 * e)]
    for e in edges:  # each difference (and the last level itself) on an edge
        xs += [np.full(x_op.size, e), np.array([e, 0.0, 0.0]), np.array([0.0, e, 0.0])]
    return [x for x in xs if x.size == x_op.size]


@pytest.mark.parametrize("name", TWINNED)
def test_key_term_point_twins_give_the_same_bits(name):
    """A key term's single-point twin (the ODE hot path) returns ``func``'s bits
    (signed zeros included), also on the three-tank's linear piece (|d| < DELTA) and
    its edges; a fit must not depend on which one ran."""
    p = plants.get(name)
    _, u_op = operating_point(name)
    for term in (t for t in p.key_terms if t.point is not None):
        for x in _twin_points(name):
            want = np.asarray(term.func(x[None, :], u_op[None, :], p), dtype=float)
            assert want.shape == (1,), term.name  # a scalar term
            got = np.float64(term.point(x, u_op, p))
            assert got.tobytes() == want[0].tobytes(), (term.name, x, got, want)


@pytest.mark.parametrize("name", TWINNED)
def test_sindy_rhs_gives_the_same_bits_with_and_without_the_twins(name):
    """The kSINDYc right-hand side at one point (the twins) equals its batched path
    (``func`` on arrays) and the single-point path without twins, bit for bit."""
    from nlsysid.identify.libraries import Monomials
    from nlsysid.identify.sindy import FeatureRHS

    p = plants.get(name)
    x_op, u_op = operating_point(name)
    n_x, n_u, n_k = x_op.size, u_op.size, len(p.key_terms)
    base = n_x + n_u + n_k
    # every base column and its products with the key terms
    combos = [(i,) for i in range(base)] + [
        (i, n_x + n_u + k) for i in range(n_x) for k in range(n_k)
    ]
    rng = np.random.default_rng(3)
    coef = rng.standard_normal((n_x, len(combos)))
    kw = {"key_sizes": [1] * n_k, "fd_scale": np.ones(n_x)}
    twinned = FeatureRHS(Monomials(combos, base), coef, p, p.key_terms, **kw)
    plain = [dataclasses.replace(t, point=None) for t in p.key_terms]
    untwinned = FeatureRHS(Monomials(combos, base), coef, p, plain, **kw)
    assert twinned._points is not None and untwinned._points is None
    for x in _twin_points(name)[:120]:
        a = twinned(0.0, x, u_op)
        assert a.tobytes() == untwinned(0.0, x, u_op).tobytes()
        assert a.tobytes() == twinned.many(x[None, :], u_op[None, :])[0].tobytes()


@pytest.mark.parametrize("name", ALL)
def test_output_on_one_state_and_on_a_record(name):
    p = plants.get(name)
    x_op, _ = operating_point(name)
    y = p.output(x_op)
    assert y.shape == (p.n_outputs,)
    # at the operating point the output is the measured states, y = C x
    np.testing.assert_allclose(y, x_op[list(p.output_states)], rtol=1e-15)
    np.testing.assert_allclose(p.output_matrix() @ x_op, y, rtol=1e-15)
    # a record (N, n_x) gives (N, n_y), row by row the same as one state at a time
    xs = np.vstack([x_op, 0.5 * x_op, 1.5 * x_op, 3.0 * x_op])
    ys = p.output(xs)
    assert ys.shape == (4, p.n_outputs)
    for xi, yi in zip(xs, ys, strict=True):
        np.testing.assert_array_equal(p.output(xi), yi)


@pytest.mark.parametrize("name", ALL)
def test_get_with_overrides_changes_a_parameter(name):
    default = plants.get(name)
    pname, value = next(iter(default.params.items()))
    lo, hi = default.param_info()[pname]["bounds"]
    new = value * 1.1 if value != 0 else 1.0
    if not lo < new < hi:
        new = value * 0.9
    p = plants.get(name, **{pname: new})
    assert p.params[pname] == new
    assert {k: v for k, v in p.params.items() if k != pname} == {
        k: v for k, v in default.params.items() if k != pname
    }
    assert p != default
    with pytest.raises(TypeError):
        plants.get(name, no_such_parameter=1.0)


@pytest.mark.parametrize("name", ALL)
def test_replace_and_pickle_round_trip(name):
    p = plants.get(name)
    q = dataclasses.replace(p, horizon=2 * p.horizon)
    assert q.horizon == 2 * p.horizon and q.params == p.params and type(q) is type(p)
    assert p.replace(horizon=2 * p.horizon) == q
    r = pickle.loads(pickle.dumps(q))
    assert r == q and type(r) is type(q)
    x_op, u_op = operating_point(name)
    np.testing.assert_array_equal(r.rhs(0.0, x_op, u_op), p.rhs(0.0, x_op, u_op))
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.horizon = 1.0  # type: ignore[misc]


@pytest.mark.parametrize("name", ALL)
def test_nan_parameter_is_rejected_by_name(name):
    for pname in plants.get(name).params:
        with pytest.raises(PlantConfigError, match=rf"\b{pname}\b"):
            plants.get(name, **{pname: float("nan")})


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize("field", ["dt", "horizon", "prbs_period"])
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_non_positive_times_are_rejected_by_name(name, field, bad):
    with pytest.raises(PlantConfigError, match=field):
        plants.get(name, **{field: bad})


@pytest.mark.parametrize("name", ALL)
def test_horizon_shorter_than_one_sample(name):
    p = plants.get(name)
    with pytest.raises(PlantConfigError, match="horizon"):
        p.replace(horizon=0.5 * p.dt)
    with pytest.raises(ValueError, match="horizon"):
        time_grid(p, horizon=0.5 * p.dt)
    with pytest.raises(ValueError, match="dt"):
        time_grid(p, dt=0.0)
    with pytest.raises(ValueError, match="dt"):
        time_grid(p, dt=-p.dt)
    # one sample is the shortest horizon: the grid is [0, dt]
    np.testing.assert_allclose(time_grid(p, horizon=p.dt), [0.0, p.dt])


@pytest.mark.parametrize("name", ALL)
def test_inverted_prbs_range_is_a_config_error(name):
    p = plants.get(name)
    j = p.n_inputs - 1  # the last input: the message names it
    lo, hi = p.prbs_range_of(j)
    ranges = [p.prbs_range_of(i) for i in range(p.n_inputs)]
    for bad in ((hi, lo), (lo, lo)):
        if p.n_inputs == 1:
            pattern, value = r"prbs_range low.*high", bad
        else:
            pattern = rf"prbs_range\[{j}\] \({p.input_names[j]}\) low.*high"
            value = (*ranges[:j], bad)
        with pytest.raises(PlantConfigError, match=pattern):
            p.replace(prbs_range=value)


@pytest.mark.parametrize("field", ["x0", "u_init", "u_nom"])
def test_operating_data_of_wrong_length_or_nan(field):
    p = plants.get("cstr")
    good = getattr(p, field)
    with pytest.raises(PlantConfigError, match=field):
        p.replace(**{field: (*good, 1.0)})
    with pytest.raises(PlantConfigError, match=field):
        p.replace(**{field: (float("nan"),) * len(good)})


def test_out_of_bounds_parameter_is_rejected_by_name():
    with pytest.raises(PlantConfigError, match="hA"):
        plants.get("cstr", hA=-1.0)
    with pytest.raises(PlantConfigError, match="zF"):
        plants.get("distillation", zF=1.5)


def test_yaml_lists_become_tuples():
    p = plants.get("cstr", x0=[0.1, 440.0], prbs_range=[95, 105])
    assert p.x0 == (0.1, 440.0) and p.prbs_range == (95.0, 105.0)
    hash(p)


def test_unknown_plant_lists_the_registered_names():
    with pytest.raises(KeyError) as info:
        plants.get("no_such_plant")
    msg = str(info.value)
    assert "no_such_plant" in msg
    for name in PAPER_PLANTS:
        assert name in msg


def test_paper_plants_are_registered_and_importable_by_path():
    assert set(PAPER_PLANTS) <= set(plants.names())
    assert plants.names() == sorted(plants.names())
    p = plants.get("nlsysid.plants.cstr:CSTR", hA=6.5e5)
    assert isinstance(p, plants.CSTR) and p.hA == 6.5e5


# ---------------------------------------------------------------------------- steady states

# plants.md's checked values: (plant, input, expected state entries {index: value}, rtol)
STEADY = [
    ("three_tank", 0.5e-5, {0: 0.914, 1: 0.80, 2: 0.692}),
    ("cstr", 100.0, {0: 0.08235, 1: 441.81}),
    ("cstr", 102.0, {1: 440.31}),
    ("heat_exchanger", 40.0, {0: 47.018, 1: 44.58}),
    ("bioreactor", 0.30, {0: 1.5302, 1: 0.1746}),
    ("bioreactor", 0.27, {0: 1.5468}),
    ("distillation", 2.704, {0: 0.7775, 8: 0.2225}),
]


@pytest.mark.parametrize(("name", "u", "expected"), STEADY)
def test_steady_state_matches_plants_md(name, u, expected):
    p = plants.get(name)
    x = p.steady_state([u])
    for i, v in expected.items():
        assert x[i] == pytest.approx(v, rel=1e-4), (p.state_names[i], x[i], v)
    # it is steady: every rate is ~0 compared with how fast it changes over a typical range
    f = p.rhs(0.0, x, np.array([u]))
    a, _ = p.jacobian(x, [u])
    rate = np.abs(a * p.scale[None, :]).max(axis=1)
    assert np.all(np.abs(f) <= 1e-9 * rate), f
    assert np.all(np.real(p.eigenvalues(x, [u])) < 0)  # a stable operating point


# further values of plants.md, to the digits printed there (tolerance: half a last digit)
MORE_STEADY = [
    ("three_tank", 0.45e-5, (0.740, 0.648, 0.561), 5e-4),
    ("three_tank", 0.55e-5, (1.106, 0.968, 0.837), 5e-4),
    ("three_tank", 1.0e-5, (3.656, 3.200, 2.768), 5e-4),
    ("cstr", 90.0, (0.05846, None), 5e-6),
    ("cstr", 90.0, (None, 449.13), 5e-3),
    ("cstr", 110.0, (0.11865, None), 5e-6),
    ("cstr", 110.0, (None, 434.01), 5e-3),
    ("cstr", 102.0, (0.08833, 440.312), 5e-4),
    ("heat_exchanger", 36.0, (47.792, 44.659), 5e-4),
    ("heat_exchanger", 44.0, (46.384, 44.516), 5e-4),
    ("heat_exchanger", 30.0, (49.336, 44.821), 5e-4),
    ("heat_exchanger", 50.0, (45.622, 44.440), 5e-4),
    ("bioreactor", 0.27, (1.5468, 0.1330), 5e-5),
    ("bioreactor", 0.10, (1.5888, 0.0280), 5e-5),
    (
        "distillation",
        2.704,
        (0.7775, 0.6997, 0.6222, 0.5493, 0.4844, 0.4245, 0.3585, 0.2898, 0.2225),
        5e-5,
    ),
    ("distillation", 2.435, (0.6167, *[None] * 7, 0.1117), 5e-5),
    ("distillation", 2.972, (0.8786, *[None] * 7, 0.3856), 5e-5),
]


@pytest.mark.parametrize(("name", "u", "expected", "atol"), MORE_STEADY)
def test_more_steady_states_of_plants_md(name, u, expected, atol):
    x = plants.get(name).steady_state([u])
    for xi, v in zip(x, expected, strict=True):
        if v is not None:
            assert abs(xi - v) <= atol, (x, expected)


def test_three_tank_levels_scale_with_the_square_of_the_flow():
    p = plants.get("three_tank")
    x1 = p.steady_state([0.5e-5])
    for factor in (0.3, 0.9, 2.0):
        np.testing.assert_allclose(
            p.steady_state([factor * 0.5e-5]), factor**2 * x1, rtol=1e-7
        )


def test_column_is_symmetric_when_distillate_equals_bottoms():
    x = plants.get("distillation").steady_state([2.704])
    assert x[0] + x[-1] == pytest.approx(1.0, abs=1e-9)
    assert np.all(np.diff(x) < 0)  # lighter at the top


# eigenvalues of the Jacobian at plants.md's points, to the printed digits
EIGEN = [
    ("cstr", 100.0, [-2.380 - 3.038j, -2.380 + 3.038j], 5e-4),
    ("cstr", 102.0, [-1.977 - 3.092j, -1.977 + 3.092j], 5e-4),
    ("cstr", 110.0, [-0.594 - 2.827j, -0.594 + 2.827j], 5e-4),
    ("heat_exchanger", 40.0, [-0.867, -0.362], 5e-4),
    ("bioreactor", 0.27, [-3.369, -0.27], 5e-4),
    ("three_tank", 0.5e-5, [-0.04555, -0.01622], 5e-6),
    ("three_tank", 0.5e-5, [-7.353e-4], 5e-8),
]


@pytest.mark.parametrize(("name", "u", "expected", "atol"), EIGEN)
def test_eigenvalues_match_plants_md(name, u, expected, atol):
    p = plants.get(name)
    lam = p.eigenvalues(p.steady_state([u]), [u])
    for e in expected:
        assert np.min(np.abs(lam - e)) <= atol, (lam, e)


def test_column_eigenvalue_range():
    p = plants.get("distillation")
    lam = np.sort(np.real(p.eigenvalues(p.steady_state([2.704]), [2.704])))
    assert np.all(
        np.abs(np.imag(p.eigenvalues(p.steady_state([2.704]), [2.704]))) < 1e-9
    )
    assert lam[0] == pytest.approx(-26.2, abs=0.05)
    assert lam[-1] == pytest.approx(-0.0733, abs=5e-5)  # tau = 13.6 min
    assert lam[-2] == pytest.approx(-0.230, abs=5e-4)


@pytest.mark.parametrize("d", [0.1, 0.27, 0.3])
def test_bioreactor_slow_eigenvalue_is_minus_d(d):
    """The mode X + Yxs S decays at exactly -D (plants.md §4)."""
    p = plants.get("bioreactor")
    lam = p.eigenvalues(p.steady_state([d]), [d])
    assert np.min(np.abs(lam + d)) < 1e-9


def test_cstr_hopf_point_near_114():
    p = plants.get("cstr")
    guess = [0.14, 430.0]  # the high-temperature branch
    real = [
        np.real(p.eigenvalues(p.steady_state([q], x_guess=guess), [q])).max()
        for q in (114.0, 114.2, 115.0)
    ]
    assert real[0] < 0 < real[1]
    assert real[2] == pytest.approx(0.125, abs=5e-4)


def test_operating_points_are_the_initial_states():
    """CSTR and bioreactor start at the steady state under u_init (plants.md §2, §4)."""
    for name, rtol in (("cstr", 1e-4), ("bioreactor", 1e-4)):
        p = plants.get(name)
        np.testing.assert_allclose(p.steady_state(p.u_init), p.x0, rtol=rtol)


# ---------------------------------------------------------------------------- Jacobians


@pytest.mark.parametrize("name", ALL)
def test_jacobian_matches_finite_differences_at_operating_points(name):
    p = plants.get(name)
    x_op, u_op = operating_point(name)
    assert_jacobian_matches(p, x_op, u_op)
    levels = [(p.u_init[j], p.u_nom[j], *p.prbs_range_of(j)) for j in range(p.n_inputs)]
    for u in set(itertools.product(*levels)):
        x = p.steady_state(u)
        if admissible(p, x):
            assert_jacobian_matches(p, x, np.array(u))


#: the hypothesis settings of the random-state checks (admissible states are filtered)
RANDOM_STATES = settings(
    max_examples=25,
    deadline=None,
    derandomize=True,  # the same states on every run, CI's included
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)


@pytest.mark.parametrize("name", ALL)
@RANDOM_STATES
@given(data=st.data())
def test_jacobian_matches_finite_differences_at_random_states(name, data):
    """Random admissible states within +-30 % of the operating state, random inputs."""
    p = plants.get(name)
    assert_jacobian_matches(p, *random_point(p, data))


def random_point(p: plants.Plant, data: Any) -> tuple[np.ndarray, np.ndarray]:
    """A hypothesis-drawn admissible state within +-30 % of the operating state (scaled
    by the state scale where the state is small) and an input within the PRBS range."""
    x_op, _ = operating_point(p.name)
    span = np.maximum(np.abs(x_op), 0.1 * p.scale)
    delta = data.draw(hnp.arrays(float, p.n_states, elements=st.floats(-0.3, 0.3)))
    x = x_op + delta * span
    assume(admissible(p, x))
    u = []
    for j in range(p.n_inputs):
        lo, hi = p.prbs_range_of(j)
        frac = data.draw(st.floats(0.0, 1.0))
        u.append(lo + frac * (hi - lo))
    return x, np.array(u)


@functools.cache
def visited_states(name: str) -> np.ndarray:
    """States the plant passes through under its step (the first tenth skipped)."""
    p = plants.get(name)
    t = time_grid(p)
    u = np.repeat(np.asarray(p.u_nom, dtype=float)[None, :], t.size, axis=0)
    x = simulate(p, t, u).x
    idx = np.linspace(t.size // 10, t.size - 1, 8).astype(int)
    return x[idx]


@pytest.mark.parametrize("name", ALL)
def test_jacobian_matches_finite_differences_along_the_step_response(name):
    p = plants.get(name)
    u = np.asarray(p.u_nom, dtype=float)
    checked = 0
    for x in visited_states(name):
        if admissible(p, x):
            assert_jacobian_matches(p, x, u)
            checked += 1
    assert checked >= 4


def assert_param_derivative_matches(
    p: plants.Plant, x: np.ndarray, u: np.ndarray, names: tuple[str, ...]
) -> None:
    """Closed-form ``df/dtheta`` vs central differences of ``rhs`` in each parameter.

    Columns are scaled by the parameter's value (the change of ``f`` for a 100 % change);
    an entry tiny beside the largest of its row is held to 1e-8 of that largest, as in
    :func:`assert_jacobian_matches`.
    """
    f0 = p.rhs(0.0, x, u)
    got = p.rhs_param_derivative(x, u, f0, names)
    assert got.shape == (p.n_states, len(names))
    cols = []
    for n in names:
        v = p.params[n]
        # eps^(1/3)-sized (sensitivity.REL_STEP["central"]): at 1e-6 the reference's
        # rounding error exceeded the tolerance on a cancelling column entry
        h = REL_STEP["central"] * abs(v)
        fp = p.replace(**{n: v + h}).rhs(0.0, x, u)
        fm = p.replace(**{n: v - h}).rhs(0.0, x, u)
        cols.append((fp - fm) / (2 * h))
    values = np.array([p.params[n] for n in names])
    m, m_fd = got * values[None, :], np.column_stack(cols) * values[None, :]
    assert_rowwise_close(
        m,
        m_fd,
        m_fd,
        1e-6,
        f"{p.name}: df/dtheta {names} differs from central differences at x={x}, u={u}",
    )


ANALYTIC = [n for n in ALL if plants.get(n).analytic_params]


def test_the_paper_plants_give_every_greybox_parameter_in_closed_form():
    for name in ("three_tank", "cstr", "heat_exchanger", "bioreactor", "distillation"):
        p = plants.get(name)
        assert set(p.greybox_params) <= set(p.analytic_params), name


@pytest.mark.parametrize("name", ANALYTIC)
def test_param_derivative_matches_differences_along_the_step_response(name):
    p = plants.get(name)
    u = np.asarray(p.u_nom, dtype=float)
    names = tuple(p.analytic_params)
    checked = 0
    for x in visited_states(name):
        if admissible(p, x):
            assert_param_derivative_matches(p, x, u, names)
            # any order and any subset, one name at a time
            for n in names[::-1]:
                assert_param_derivative_matches(p, x, u, (n,))
            checked += 1
    assert checked >= 4


@pytest.mark.parametrize("name", ANALYTIC)
@RANDOM_STATES
@given(data=st.data())
def test_param_derivative_matches_differences_at_random_states(name, data):
    """Random admissible states within +-30 % of the operating state, random inputs."""
    p = plants.get(name)
    assert_param_derivative_matches(p, *random_point(p, data), tuple(p.analytic_params))


def test_a_subclass_with_its_own_rhs_does_not_inherit_the_closed_forms():
    from nlsysid.plants.cstr import CSTR

    @dataclasses.dataclass(frozen=True, kw_only=True)
    class FasterCSTR(CSTR):
        def rhs(self, t, x, u):
            return 2.0 * super().rhs(t, x, u)

    assert FasterCSTR.analytic_params == () and CSTR.analytic_params


def test_param_derivative_of_a_parameter_without_closed_form_is_refused():
    p = plants.get("distillation")
    assert "zF" not in p.analytic_params
    x, u = operating_point("distillation")
    with pytest.raises(NotImplementedError, match="zF"):
        p.rhs_param_derivative(x, u, p.rhs(0.0, x, u), ("alpha", "zF"))


def test_heat_exchanger_jacobian_far_from_the_operating_point():
    """The transient from (115, 150) °F: large end differences, still exact."""
    p = plants.get("heat_exchanger")
    for x in ([115.0, 150.0], [57.5, 89.9], [51.8, 59.1], [140.0, 45.0]):
        for fc in (36.0, 40.0, 44.0):
            assert_jacobian_matches(p, np.array(x), np.array([fc]))


def test_lmtd_limit_at_equal_end_differences():
    """Equal end differences: the LMTD is their mean, with slopes 1/2 (no 0/0)."""
    from nlsysid.plants.heat_exchanger import lmtd

    val, da, db = lmtd(10.0, 10.0)
    assert (val, da, db) == (10.0, 0.5, 0.5)
    # continuous across the switch to the limit
    for r in (1 + 2 * LMTD_EPS, 1 + 1e-2):
        exact = (10 * r - 10) / math.log(r)
        assert lmtd(10.0 * r, 10.0)[0] == pytest.approx(exact, rel=1e-12)
        assert lmtd(10.0 * r, 10.0)[0] == pytest.approx(5 * (1 + r), rel=(r - 1) ** 2)


# ---------------------------------------------------------------------------- per input


@dataclass(frozen=True, kw_only=True)
class ToyAmps(ToyMIMO):
    """ToyMIMO with inputs of different units, so a message's unit tells them apart."""

    input_units: ClassVar[tuple[str, ...]] = ("V", "A")


def test_check_input_names_the_input_that_leaves_its_range():
    # a shared pair bounds every input: the offending one is named (it was always u1)
    with pytest.raises(InputRangeError, match=r"u u2 in \[0.5, 20\].*\[-10, 10\] A"):
        ToyAmps().check_input([[0.5, 0.5], [0.5, 20.0]])
    toy = ToyAmps(u_bounds=((-10.0, 10.0), (0.0, 2.0)))
    u = np.array([[0.5, 0.5], [0.5, 3.0]])  # u1 fine, u2 beyond its own bound
    with pytest.raises(InputRangeError, match=r"u u2 in \[0.5, 3\] .* \[0, 2\] A$"):
        toy.check_input(u)
    with pytest.raises(InputRangeError, match=r"u u2 contains NaN"):
        toy.check_input([[0.5, 0.5], [0.5, np.nan]])
    # the operating-range warning names u2 (in bounds, outside [0, 1] and u_init, u_nom)
    with pytest.warns(InputRangeWarning, match=r"u u2 in \[0.5, 1.5\].* A$") as rec:
        toy.check_input([[0.5, 0.5], [0.5, 1.5]])
    assert len(rec) == 1


def test_check_input_wants_one_column_per_input():
    toy = ToyMIMO()
    toy.check_input([0.5, 0.6])  # one sample of both inputs
    with pytest.raises(ValueError, match=r"shape \(3, 1\), expected \(N, 2\)"):
        toy.check_input(np.zeros((3, 1)))


def test_per_input_ranges_and_their_accessors():
    toy = ToyMIMO(
        prbs_range=[[0.0, 1.0], [0.2, 0.8]],  # Hydra's lists of lists
        u_bounds=[[-1.0, 2.0], [0.0, 1.0]],
        prbs_period=[1.0, 3.0],
    )
    assert toy.prbs_range == ((0.0, 1.0), (0.2, 0.8))
    assert toy.u_bounds == ((-1.0, 2.0), (0.0, 1.0))
    assert (toy.prbs_range_of(1), toy.input_bounds_of(1)) == ((0.2, 0.8), (0.0, 1.0))
    assert (toy.prbs_period_of(0), toy.prbs_period_of(1)) == (1.0, 3.0)
    # a shared pair is every input's
    shared = ToyMIMO()
    assert shared.prbs_range_of(1) == shared.prbs_range == (0.0, 1.0)
    assert shared.input_bounds_of(1) == shared.input_bounds() == (-10.0, 10.0)
    assert pickle.loads(pickle.dumps(toy)) == toy
    with pytest.raises(IndexError, match="input index 2 out of range"):
        toy.prbs_range_of(2)
    with pytest.raises(ValueError, match=r"u_bounds is per input.*input_bounds_of"):
        toy.input_bounds()
    # a one-input plant's single pair in a tuple is stored as the pair (SISO readers)
    assert plants.get("cstr", prbs_range=[[95, 105]]).prbs_range == (95.0, 105.0)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        (
            "prbs_range",
            ((0.0, 1.0),) * 3,
            r"prbs_range must be one pair .* got 3 pair",
        ),
        ("prbs_range", ((0.0, 1.0), (0.5,)), r"prbs_range\[1\] \(u2\) must be a pair"),
        ("prbs_range", ((0.0, 1.0), (0.5, 0.2)), r"prbs_range\[1\] \(u2\) low \(0.5\)"),
        ("prbs_range", (0.0, 1.0, 2.0), "prbs_range must be one pair"),
        ("u_bounds", ((0.0, 1.0), (2.0, 2.0)), r"u_bounds\[1\] \(u2\) low \(2.0\)"),
        ("u_bounds", (math.nan, 1.0), r"u_bounds low \(nan\)"),
        ("prbs_period", (1.0, 0.0), r"prbs_period\[1\] \(u2\) must be positive"),
        ("prbs_period", (1.0, 2.0, 3.0), "prbs_period must be one period or 2 periods"),
    ],
)
def test_bad_per_input_operating_data_name_the_field_and_the_input(field, value, match):
    with pytest.raises(PlantConfigError, match=match):
        ToyMIMO(**{field: value})


def test_an_input_bounds_override_and_u_bounds_combine():
    col = plants.get("distillation")  # input_bounds: D >= 0 and B >= 0 given V
    assert col.input_bounds_of(0) == col.input_bounds() == (2.204, 3.204)
    narrower = col.replace(u_bounds=(0.0, 2.9))  # u_bounds, once ignored, now counts
    assert narrower.input_bounds_of(0) == (2.204, 2.9)
    with pytest.raises(InputRangeError, match=r"L in \[2.95, 2.95\].*\[2.204, 2.9\]"):
        narrower.check_input([2.95])


# ---------------------------------------------------------------------------- the LV column


def lv() -> plants.Plant:
    return plants.get("distillation_lv")


def test_lv_column_is_the_siso_column_with_v_an_input():
    p, col = lv(), plants.get("distillation")
    assert (p.input_names, p.output_names) == (("L", "V"), ("xD", "xB"))
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = rng.uniform(0.05, 0.95, 9)
        ell = rng.uniform(2.4, 3.0)
        np.testing.assert_array_equal(
            p.rhs(0.0, x, np.array([ell, col.V])), col.rhs(0.0, x, np.array([ell]))
        )
        a, b = p.jacobian(x, [ell, col.V])
        a_col, b_col = col.jacobian(x, [ell])
        np.testing.assert_array_equal(a, a_col)
        np.testing.assert_array_equal(b[:, :1], b_col)
    assert p.greybox_params == col.greybox_params and p.key_terms == col.key_terms


def test_lv_column_starts_at_rest_at_the_nominal_point():
    p = lv()
    np.testing.assert_allclose(p.steady_state(p.u_init), p.x0, rtol=1e-12, atol=0)
    assert p.x0[0] == pytest.approx(0.7775, abs=5e-5)
    assert p.x0[-1] == pytest.approx(0.2225, abs=5e-5)
    # each input moves both outputs at steady state; reflux up: purer top, wetter bottom
    up_l = p.steady_state((p.u_nom[0], p.u_init[1]))
    up_v = p.steady_state((p.u_init[0], p.u_nom[1]))
    assert up_l[0] > p.x0[0] and up_l[-1] > p.x0[-1]
    assert up_v[0] < p.x0[0] and up_v[-1] < p.x0[-1]


def test_lv_prbs_corners_keep_both_products_positive():
    p = lv()
    corners = np.array(list(itertools.product(p.prbs_range_of(0), p.prbs_range_of(1))))
    d, b = p.product_flows(corners)
    assert d.min() == pytest.approx(0.25) and b.min() == pytest.approx(0.25)
    p.check_input(corners)  # no error, no warning
    d, b = p.product_flows([p.u_init, p.u_nom])
    np.testing.assert_allclose([d, b], 0.5)


@pytest.mark.parametrize(
    ("u", "match"),
    [
        ([[2.7, 3.2], [3.0, 2.9]], r"\(L, V\) = \(3, 2.9\) at row 1 gives D = .* -0.1"),
        ([[2.0, 3.1]], r"\(L, V\) = \(2, 3.1\) gives B = L \+ qF F - V = -0.1"),
        ([[-0.1, 3.2]], r"L in \[-0.1, -0.1\] leaves the admissible range \[0, inf\]"),
    ],
)
def test_lv_joint_limit_is_checked_on_every_row(u, match):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InputRangeWarning)  # outside the PRBS range too
        with pytest.raises(InputRangeError, match=match):
            lv().check_input(u)


def test_lv_operating_data_are_checked_jointly_at_construction():
    with pytest.raises(
        PlantConfigError, match=r"prbs_range corner \(L, V\) = \(3.2, 3.1\)"
    ):
        plants.get("distillation_lv", prbs_range=((2.6, 3.2), (3.1, 3.3)))
    with pytest.raises(PlantConfigError, match=r"u_nom \(L, V\) = \(3, 2.9\) gives D"):
        plants.get("distillation_lv", u_nom=(3.0, 2.9))
    with pytest.raises(ValueError, match="limited jointly"):
        lv().input_bounds()
