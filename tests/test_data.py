"""``Trajectory``: time-first arrays, validated on construction, errors naming the field."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nlsysid import Trajectory
from nlsysid.data import TrajectoryError


def record(n: int = 6, n_u: int = 1, n_x: int = 2) -> dict:
    t = np.arange(n) * 0.5
    return {
        "t": t,
        "u": np.ones((n, n_u)),
        "x": np.column_stack([t] * n_x),
        "y": t[:, None] ** 2,
    }


def test_shapes_and_views():
    tr = Trajectory(**record(), name="r", meta={"plant": "cstr"})
    assert (
        tr.n_samples == 6
        and tr.n_inputs == 1
        and tr.n_states == 2
        and tr.n_outputs == 1
    )
    assert tr.dt == 0.5 and tr.is_uniform
    assert tr.meta == {"plant": "cstr"} and tr.name == "r"


def test_one_dimensional_arrays_become_columns():
    r = record()
    tr = Trajectory(t=r["t"], u=r["u"][:, 0], y=r["y"][:, 0])
    assert tr.u.shape == (6, 1) and tr.y.shape == (6, 1) and tr.x is None
    assert tr.n_states == 0


def test_inputs_are_copied_to_float_and_meta_to_a_dict():
    r = record()
    meta = {"seed": 1}
    tr = Trajectory(t=list(range(6)), u=np.arange(6), y=np.arange(6), meta=meta)
    assert tr.t.dtype == float and tr.u.dtype == float
    meta["seed"] = 2
    assert tr.meta["seed"] == 1
    assert isinstance(Trajectory(**r).meta, dict)


@pytest.mark.parametrize("field", ["u", "x", "y"])
def test_mismatched_lengths_name_the_field(field):
    r = record()
    r[field] = r[field][:-1]
    with pytest.raises(TrajectoryError, match=rf"^{field} has 5 samples but t has 6"):
        Trajectory(**r)


@pytest.mark.parametrize("field", ["t", "u", "x", "y"])
def test_non_numeric_values_name_the_field(field):
    r = record()
    r[field] = ["a"] * len(r["t"])
    with pytest.raises(TrajectoryError, match=rf"^{field} must be numeric"):
        Trajectory(**r)


@pytest.mark.parametrize("field", ["u", "x", "y"])
def test_three_dimensional_array_names_the_field(field):
    r = record()
    r[field] = r[field][:, :, None]
    with pytest.raises(TrajectoryError, match=rf"^{field} must be 1-D or 2-D"):
        Trajectory(**r)


@settings(max_examples=30, deadline=None)
@given(
    field=st.sampled_from(["u", "x", "y"]),
    k=st.integers(0, 5),
    bad=st.sampled_from([np.nan, np.inf, -np.inf]),
)
def test_nonfinite_values_name_the_field_and_sample(field, k, bad):
    r = record()
    r[field] = r[field].copy()
    r[field][k, -1] = bad
    with pytest.raises(
        TrajectoryError, match=rf"^{field} contains NaN or inf at sample {k}$"
    ):
        Trajectory(**r)


def test_a_diverged_free_run_may_hold_nan_in_x_and_y_but_never_in_u():
    r = record()
    r["y"] = r["y"].copy()
    r["y"][3:] = np.nan
    r["x"] = r["x"].copy()
    r["x"][4:] = np.inf
    tr = Trajectory(**r, allow_nonfinite=True)
    assert np.isnan(tr.y[3:]).all()
    r["u"] = r["u"].copy()
    r["u"][2] = np.nan
    with pytest.raises(TrajectoryError, match="u contains NaN or inf at sample 2"):
        Trajectory(**r, allow_nonfinite=True)


@settings(max_examples=30, deadline=None)
@given(k=st.integers(1, 7), repeat=st.booleans())
def test_non_monotone_time_names_the_sample(k, repeat):
    t = np.arange(8.0)
    t[k] = t[k - 1] if repeat else t[k - 1] - 0.5
    n = t.size
    with pytest.raises(
        TrajectoryError, match=rf"^t is not strictly increasing at sample {k}$"
    ):
        Trajectory(t=t, u=np.zeros(n), y=np.zeros(n))


@pytest.mark.parametrize(
    ("t", "match"),
    [
        (np.array([]), "non-empty"),
        (np.zeros((2, 2)), "1-D"),
        (np.array([0.0, np.nan, 2.0]), "t contains NaN"),
        (np.array([0.0, 1.0, np.inf]), "t contains NaN"),
    ],
)
def test_bad_time_vectors(t, match):
    n = t.shape[0] if t.ndim else 0
    with pytest.raises(TrajectoryError, match=match):
        Trajectory(t=t, u=np.zeros(n), y=np.zeros(n))


def test_trajectory_error_is_a_value_error():
    assert issubclass(TrajectoryError, ValueError)


def test_sample_time_of_a_non_uniform_grid():
    t = np.array([0.0, 0.1, 0.2, 0.35, 0.45])
    tr = Trajectory(t=t, u=np.zeros(5), y=np.zeros(5))
    assert not tr.is_uniform
    with pytest.raises(TrajectoryError, match="sample 3"):
        tr.dt
    with pytest.raises(TrajectoryError, match="single sample"):
        Trajectory(t=[0.0], u=[0.0], y=[0.0]).dt
    # rounding of k * dt is still uniform
    g = np.arange(1001) * 0.01
    assert Trajectory(t=g, u=np.zeros(g.size), y=np.zeros(g.size)).dt == pytest.approx(
        0.01
    )


def test_slicing_keeps_all_fields_aligned():
    tr = Trajectory(**record(), meta={"a": 1})
    head = tr[:3]
    assert head.n_samples == 3 and head.x.shape == (3, 2) and head.meta == {"a": 1}
    np.testing.assert_array_equal(head.y, tr.y[:3])
    mask = np.array([True, False, True, False, True, False])
    picked = tr[mask]
    np.testing.assert_array_equal(picked.t, tr.t[mask])
    np.testing.assert_array_equal(picked.x, tr.x[mask])
    no_x = Trajectory(t=tr.t, u=tr.u, y=tr.y)[1:4]
    assert no_x.x is None and no_x.n_samples == 3
    with pytest.raises(TrajectoryError, match="strictly increasing"):
        tr[::-1]  # reversed time is rejected, not silently accepted


def test_with_validates_again():
    tr = Trajectory(**record())
    assert tr.with_(name="new").name == "new"
    with pytest.raises(TrajectoryError, match=r"^y has 2 samples"):
        tr.with_(y=np.zeros(2))


def test_frozen_and_picklable():
    tr = Trajectory(**record(), meta={"plant": "cstr"})
    with pytest.raises(AttributeError):
        tr.t = np.zeros(6)  # type: ignore[misc]
    back = pickle.loads(pickle.dumps(tr))
    np.testing.assert_array_equal(back.x, tr.x)
    assert back.meta == tr.meta


def test_to_frame_columns():
    tr = Trajectory(**record())
    df = tr.to_frame()
    assert list(df.columns) == ["t", "u0", "x0", "x1", "y0"]
    assert len(df) == 6
    named = tr.to_frame({"u": ["qc"], "x": ["Ca", "T"], "y": ["T_meas"]})
    assert list(named.columns) == ["t", "qc", "Ca", "T", "T_meas"]
    np.testing.assert_array_equal(named["T_meas"].to_numpy(), tr.y[:, 0])
