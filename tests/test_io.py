"""Measured data in: CSV -> Trajectory (clear errors), the Cascaded Tanks loader offline."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nlsysid import io
from nlsysid.data import Trajectory


def write(tmp_path: Path, text: str, name: str = "data.csv") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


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


GOOD = (
    "time,pump,level,h_up\n0,1.0,0.0,0.5\n1,1.0,0.5,0.7\n2,0.0,0.8,0.6\n3,0.5,0.9,0.4\n"
)


# ---------------------------------------------------------------------- read_csv


def test_read_csv_time_column(tmp_path):
    traj = io.read_csv(
        write(tmp_path, GOOD), time="time", inputs="pump", outputs="level"
    )
    assert isinstance(traj, Trajectory)
    np.testing.assert_array_equal(traj.t, [0, 1, 2, 3])
    assert traj.u.shape == (4, 1) and traj.y.shape == (4, 1) and traj.x is None
    np.testing.assert_array_equal(traj.y[:, 0], [0.0, 0.5, 0.8, 0.9])
    assert traj.meta["input_names"] == ["pump"] and traj.name == "data"


def test_read_csv_states_and_column_order(tmp_path):
    traj = io.read_csv(
        write(tmp_path, GOOD),
        time="time",
        inputs=["pump"],
        outputs=["level"],
        states=["h_up", "level"],
    )
    assert traj.x.shape == (4, 2)
    np.testing.assert_array_equal(traj.x[:, 0], [0.5, 0.7, 0.6, 0.4])
    np.testing.assert_array_equal(traj.x[:, 1], traj.y[:, 0])


def test_read_csv_uniform_dt_without_time_column(tmp_path):
    p = write(tmp_path, "u;y\n1;2\n3;4\n5;6\n")
    traj = io.read_csv(p, dt=0.5, t0=10.0, inputs="u", outputs="y", delimiter=";")
    np.testing.assert_allclose(traj.t, [10.0, 10.5, 11.0])
    assert traj.dt == pytest.approx(0.5)


def test_read_csv_quoted_header_blank_and_comment_lines(tmp_path):
    p = write(tmp_path, '# a comment\n"t", "u", "y"\n\n0, 1, 2\n1, 1, 3\n')
    traj = io.read_csv(p, time="t", inputs="u", outputs="y")
    np.testing.assert_array_equal(traj.y[:, 0], [2.0, 3.0])


def test_write_read_round_trip(tmp_path, first_order):
    from nlsysid.signals import PRBS
    from nlsysid.simulate import simulate_excitation

    data = simulate_excitation(
        first_order, PRBS(), rng=np.random.default_rng(0), horizon=2.0
    )
    p = io.write_csv(
        data, tmp_path / "rt.csv", names={"u": ["u"], "x": ["x"], "y": ["y"]}
    )
    back = io.read_csv(p, time="t", inputs="u", outputs="y", states="x")
    np.testing.assert_array_equal(back.t, data.t)
    np.testing.assert_array_equal(back.u, data.u)
    np.testing.assert_array_equal(back.y, data.y)
    np.testing.assert_array_equal(back.x, data.x)


@pytest.mark.parametrize(
    ("text", "kwargs", "match"),
    [
        (GOOD, {"outputs": "depth"}, r"line 1: missing column\(s\) \['depth'\]"),
        (
            "time,pump,level\n0,1,2\n1,1\n",
            {},
            r"line 3: ragged row with 2 fields, the header \(line 1\) has 3",
        ),
        (
            "time,pump,level\n0,1,2\n1,1,nan\n",
            {},
            r"line 3, column 'level': non-finite",
        ),
        ("time,pump,level\n0,1,2\n1,,3\n", {}, r"line 3, column 'pump': missing value"),
        (
            "time,pump,level\n0,1,2\n1,abc,3\n",
            {},
            r"line 3, column 'pump': 'abc' is not",
        ),
        (
            "time,pump,level\n0,1,2\n1,1,3\n1,1,4\n",
            {},
            r"line 4, column 'time': duplicated time 1 after 1 on line 3",
        ),
        (
            "time,pump,level\n0,1,2\n2,1,3\n1,1,4\n",
            {},
            r"line 4, column 'time': decreasing \(non-monotone\) time",
        ),
        (
            "time,pump,level\n0,1,2\n1,1,3\n2.5,1,4\n",
            {"require_uniform": True},
            r"line 4, column 'time': non-uniform sample time",
        ),
        ("time,pump,level\n", {}, r"no data rows"),
        ("", {}, r"empty file"),
    ],
)
def test_read_csv_bad_files_name_line_and_column(tmp_path, text, kwargs, match):
    args = {"time": "time", "inputs": "pump", "outputs": "level"} | kwargs
    with pytest.raises(io.DataFormatError, match=match):
        io.read_csv(write(tmp_path, text), **args)


def test_read_csv_non_uniform_allowed_unless_required(tmp_path):
    p = write(tmp_path, "time,pump,level\n0,1,2\n1,1,3\n2.5,1,4\n")
    traj = io.read_csv(p, time="time", inputs="pump", outputs="level")
    assert not traj.is_uniform


def test_read_csv_time_or_dt(tmp_path):
    p = write(tmp_path, GOOD)
    with pytest.raises(io.DataFormatError, match=r"exactly one of time= .* or dt="):
        io.read_csv(p, inputs="pump", outputs="level")
    with pytest.raises(io.DataFormatError, match="exactly one"):
        io.read_csv(p, time="time", dt=1.0, inputs="pump", outputs="level")
    with pytest.raises(io.DataFormatError, match="dt must be a positive"):
        io.read_csv(p, dt=-1.0, inputs="pump", outputs="level")
    with pytest.raises(io.DataFormatError, match="more than once"):
        io.read_csv(p, time="time", inputs="pump", outputs="pump")
    with pytest.raises(FileNotFoundError, match="no such file"):
        io.read_csv(tmp_path / "nope.csv", time="time", inputs="pump", outputs="level")


# ---------------------------------------------------------------------- shared data


def test_shared_data_dir_env_override(monkeypatch, tmp_path):
    monkeypatch.setenv(io.SHARED_DATA_ENV, str(tmp_path))
    assert io.shared_data_dir() == tmp_path
    with pytest.raises(io.DataUnavailableError, match="Cascaded Tanks data not found"):
        io.cascaded_tanks_csv()
    with pytest.raises(io.DataUnavailableError, match=io.SHARED_DATA_ENV):
        io.load_cascaded_tanks(cache_dir=tmp_path / "cache")


def test_shared_data_dir_default_is_beside_the_repository(monkeypatch):
    monkeypatch.delenv(io.SHARED_DATA_ENV, raising=False)
    root = io.repo_root()
    assert root is not None
    assert io.shared_data_dir() == (root / ".." / "shared" / "data").resolve()


def _fake_csv(path: Path, n: int = io.CASCADED_TANKS_N) -> Path:
    rng = np.random.default_rng(1)
    a = rng.uniform(0, 10, size=(n, 4))
    lines = ['"uEst","uVal","yEst","yVal","Ts",']
    for k, row in enumerate(a):
        ts = "4" if k == 0 else ""
        lines.append(",".join(f"{v:.6g}" for v in row) + f",{ts},")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def test_offline_copy_layout_and_loader_without_network(tmp_path):
    """The nonlinear-benchmarks loader reads the copy built from a CSV (no download)."""
    from scipy.io import loadmat

    csv_path = _fake_csv(tmp_path / "shared" / "cascaded_tanks" / "dataBenchmark.csv")
    root = io.build_cascaded_tanks_copy(tmp_path / "shared", tmp_path / "cache")
    assert root.parent == tmp_path / "cache"
    mat = root / "Cascaded_Tanks" / "CascadedTanksFiles" / "dataBenchmark.mat"
    zip_ = root / "Cascaded_Tanks" / "CascadedTanksFiles.zip"
    assert mat.is_file() and zip_.is_file() and zip_.stat().st_size == 0
    m = loadmat(mat)
    for key in ("uEst", "uVal", "yEst", "yVal"):
        assert m[key].shape == (1024, 1)
    assert m["Ts"].tolist() == [[4.0]]
    data = io.load_cascaded_tanks(dir_placement=root)
    raw = io.read_cascaded_tanks_csv(csv_path)
    np.testing.assert_array_equal(data.train.u[:, 0], raw["uEst"])
    np.testing.assert_array_equal(data.test.y[:, 0], raw["yVal"])
    assert data.sampling_time == 4.0 and data.n_init == 50
    np.testing.assert_array_equal(data.train.t[:3], [0.0, 4.0, 8.0])
    # reused, not rebuilt
    assert io.build_cascaded_tanks_copy(csv_path, tmp_path / "cache") == root


def test_cascaded_tanks_csv_errors(tmp_path):
    p = _fake_csv(tmp_path / "short.csv", n=10)
    with pytest.raises(
        io.DataFormatError, match="10 data rows, the benchmark has 1024"
    ):
        io.read_cascaded_tanks_csv(p)
    q = write(tmp_path, "uEst,uVal,yEst\n1,2,3\n", "cols.csv")
    with pytest.raises(
        io.DataFormatError, match=r"missing column\(s\) \['yVal', 'Ts'\]"
    ):
        io.read_cascaded_tanks_csv(q)
    with pytest.raises(io.DataUnavailableError, match="dir_placement must hold"):
        io.load_cascaded_tanks(dir_placement=tmp_path)
    good = _fake_csv(tmp_path / "good.csv").read_text().splitlines()
    for ts in ("0", "-4", "nan"):
        bad = [*good[:1], good[1].replace(",4,", f",{ts},"), *good[2:]]
        r = write(tmp_path, "\n".join(bad) + "\n", f"ts{ts}.csv")
        with pytest.raises(
            io.DataFormatError,
            match=r"line 2, column 'Ts': sample time must be positive",
        ):
            io.read_cascaded_tanks_csv(r)
    bad = [*good[:3], "nan," + good[3].split(",", 1)[1], *good[4:]]
    with pytest.raises(
        io.DataFormatError, match=r"line 4, column 'uEst': 'nan' is not a finite number"
    ):
        io.read_cascaded_tanks_csv(write(tmp_path, "\n".join(bad) + "\n", "n.csv"))


def test_read_csv_not_utf8_far_into_the_file_names_its_line(tmp_path):
    """The decoder reads in chunks: the line is counted over the whole file."""
    body = "".join(f"{k},1,{k}\n" for k in range(3000))
    p = tmp_path / "late.csv"
    p.write_bytes(("time,pump,level\n" + body).encode() + b"3000,1,\xb0\n")
    with pytest.raises(io.DataFormatError, match=r"late.csv, line 3002: not UTF-8"):
        io.read_csv(p, time="time", inputs="pump", outputs="level")


def test_read_csv_column_names_from_an_array(tmp_path):
    p = write(tmp_path, GOOD)
    traj = io.read_csv(p, time="time", inputs=np.array(["pump"]), outputs=("level",))
    assert traj.u.shape[1] == 1


def test_read_csv_not_utf8_or_columns_not_names(tmp_path):
    p = tmp_path / "latin1.csv"
    p.write_bytes("time,pump,level\n0,1,2\n1,1,3 # 20 \xb0C\n".encode("latin-1"))
    with pytest.raises(io.DataFormatError, match=r"latin1.csv, line 3: not UTF-8"):
        io.read_csv(p, time="time", inputs="pump", outputs="level")
    q = write(tmp_path, GOOD)
    with pytest.raises(TypeError, match=r"input columns must be given by name .*got 1"):
        io.read_csv(q, time="time", inputs=1, outputs="level")


def test_load_cascaded_tanks_shared_copy(cascaded_tanks_data):
    """The real benchmark through the loader: 1024 + 1024 samples, Ts = 4 s."""
    data = cascaded_tanks_data
    assert data.train.n_samples == data.test.n_samples == 1024
    assert data.sampling_time == 4.0
    assert data.test.meta["units"]["y"] == "V"
    # sensor clip at 10 V in both records (the overflow)
    assert data.train.y.max() == pytest.approx(10.0)
    assert data.test.y.max() == pytest.approx(10.0)
    # the train-mean predictor: about 2.1 V on the test record (published: 2.13)
    rmse = float(np.sqrt(np.mean((data.test.y - data.train.y.mean()) ** 2)))
    assert 2.0 < rmse < 2.2
