"""The Cascaded Tanks benchmark (Schoukens, Mattsson, Wigren, Noël 2016) as trajectories.

:func:`load_cascaded_tanks` goes through the ``nonlinear-benchmarks`` package's loader. In
normal use the loader downloads the data; offline (tests, CI) it is pointed at a copy
built by :func:`build_cascaded_tanks_copy` from the shared CSV
(``<repo>/../shared/data/cascaded_tanks/dataBenchmark.csv``, or the folder named by the
environment variable ``NLSYSID_SHARED_DATA``), laid out exactly as the loader expects:
``D/Cascaded_Tanks/CascadedTanksFiles/dataBenchmark.mat`` (keys ``uEst, uVal, yEst,
yVal`` as (1024, 1) arrays, ``Ts = [[4.0]]``) beside an (empty) placeholder
``D/Cascaded_Tanks/CascadedTanksFiles.zip``, loaded with ``dir_placement=D``. The copy
lives in a cache or temporary folder, never in the repository.
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nlsysid.data import Trajectory
from nlsysid.io.delimited import check_row_length, parse_number, read_rows
from nlsysid.io.errors import DataFormatError, DataUnavailableError
from nlsysid.io.shared import default_cache_dir, shared_file

#: the shared copy of the Cascaded Tanks benchmark, relative to the shared data folder
CASCADED_TANKS_CSV = Path("cascaded_tanks") / "dataBenchmark.csv"
#: samples per record of the Cascaded Tanks benchmark
CASCADED_TANKS_N = 1024


def cascaded_tanks_csv(data_dir: str | os.PathLike[str] | None = None) -> Path:
    """Path of the shared Cascaded Tanks CSV; :class:`DataUnavailableError` if absent.

    Parameters
    ----------
    data_dir : path-like, optional
        The shared data folder (default :func:`shared_data_dir`), or the CSV itself.
    """
    return shared_file(data_dir, CASCADED_TANKS_CSV, "Cascaded Tanks")


def read_cascaded_tanks_csv(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The shared ``dataBenchmark.csv``: columns ``uEst, uVal, yEst, yVal`` (1024 rows)
    and ``Ts`` on the first row only. Returns ``{"uEst": (1024,), ..., "Ts": 4.0}``."""
    path = Path(path)
    header, header_line, rows = read_rows(path, ",", "")
    keys = ("uEst", "uVal", "yEst", "yVal")
    missing = [k for k in (*keys, "Ts") if k not in header]
    if missing:
        raise DataFormatError(
            f"{path}, line {header_line}: missing column(s) {missing}; header {header}"
        )
    out: dict[str, Any] = {k: np.empty(len(rows)) for k in keys}
    ts_raw = ""
    for k, (line_no, fields) in enumerate(rows):
        check_row_length(path, line_no, fields, len(header))
        for key in keys:
            raw = fields[header.index(key)].strip()
            out[key][k] = parse_number(
                path, line_no, key, raw, f"{raw!r} is not a finite number"
            )
        if k == 0:
            ts_raw = fields[header.index("Ts")].strip()
    try:
        ts = float(ts_raw)
    except ValueError:
        raise DataFormatError(
            f"{path}, line {rows[0][0] if rows else header_line}, column 'Ts': sample "
            f"time {ts_raw!r} is not a number"
        ) from None
    if not (math.isfinite(ts) and ts > 0):
        raise DataFormatError(
            f"{path}, line {rows[0][0]}, column 'Ts': sample time must be positive and "
            f"finite, got {ts_raw!r}"
        )
    if len(rows) != CASCADED_TANKS_N:
        raise DataFormatError(
            f"{path}: {len(rows)} data rows, the benchmark has {CASCADED_TANKS_N}"
        )
    out["Ts"] = ts
    return out


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def build_cascaded_tanks_copy(
    data_dir: str | os.PathLike[str] | None = None,
    cache_dir: str | os.PathLike[str] | None = None,
) -> Path:
    """Lay the shared CSV out as the ``nonlinear-benchmarks`` loader's offline folder.

    Writes ``D/Cascaded_Tanks/CascadedTanksFiles/dataBenchmark.mat`` (``uEst, uVal, yEst,
    yVal`` as (1024, 1) float arrays, ``Ts = [[4.0]]``) and an empty placeholder
    ``D/Cascaded_Tanks/CascadedTanksFiles.zip`` (the loader skips the download when the
    zip exists) and returns ``D``. ``D`` is ``<cache_dir>/nb-<sha256 of the CSV>[:12]``,
    so a changed CSV gets a fresh copy; an existing complete copy is reused.

    Parameters
    ----------
    data_dir : path-like, optional
        The shared data folder or the CSV itself (default :func:`shared_data_dir`).
    cache_dir : path-like, optional
        Parent of the copy (default :func:`default_cache_dir`).
    """
    from scipy.io import savemat

    csv_path = cascaded_tanks_csv(data_dir)
    parent = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    root = parent / f"nb-{_sha256(csv_path)[:12]}"
    bench = root / "Cascaded_Tanks"
    files = bench / "CascadedTanksFiles"
    mat = files / "dataBenchmark.mat"
    zip_placeholder = bench / "CascadedTanksFiles.zip"
    if mat.is_file() and zip_placeholder.is_file():
        return root
    data = read_cascaded_tanks_csv(csv_path)
    files.mkdir(parents=True, exist_ok=True)
    arrays = {k: data[k].reshape(-1, 1) for k in ("uEst", "uVal", "yEst", "yVal")}
    # write then rename, so that a concurrent reader never sees half a file
    tmp = files / f".dataBenchmark.{os.getpid()}.mat"
    savemat(tmp, {**arrays, "Ts": np.array([[float(data["Ts"])]])})
    tmp.replace(mat)
    zip_placeholder.touch()
    return root


@dataclass(frozen=True)
class BenchmarkData:
    """An estimation and a test record of a benchmark, with its evaluation convention.

    Attributes
    ----------
    train, test : Trajectory
        Estimation and test (validation) records, ``t = k Ts`` from 0, ``x = None``.
    n_init : int
        The ``nonlinear-benchmarks`` state-initialisation window of the test record
        (its convention scores ``test.y[n_init:]``; 50 for Cascaded Tanks in 1.0.1).
    sampling_time : float
        Ts in the data's time unit.
    source : str
        Where it came from (the loader folder, or ``"download"``).
    """

    train: Trajectory
    test: Trajectory
    n_init: int
    sampling_time: float
    source: str


def load_cascaded_tanks(
    *,
    dir_placement: str | os.PathLike[str] | None = None,
    offline: bool = True,
    data_dir: str | os.PathLike[str] | None = None,
    cache_dir: str | os.PathLike[str] | None = None,
    force_download: bool = False,
) -> BenchmarkData:
    """The Cascaded Tanks benchmark through ``nonlinear_benchmarks.Cascaded_Tanks``.

    Parameters
    ----------
    dir_placement : path-like, optional
        A folder laid out as the loader expects (see :func:`build_cascaded_tanks_copy`);
        passed on as ``dir_placement``. Takes precedence over ``offline``.
    offline : bool
        True (default): build the offline copy from the shared CSV in ``cache_dir`` and
        load it (no network); :class:`DataUnavailableError` if the shared CSV is absent.
        False: the loader's normal use, which downloads the data into its own cache
        (``~/.nonlinear_benchmarks``) on first use.
    data_dir, cache_dir : path-like, optional
        The shared data folder (or CSV) and where the copy is built.
    force_download : bool
        Passed to the loader (only meaningful with ``offline=False``).

    Returns
    -------
    BenchmarkData
        Estimation and test trajectories, ``n_init`` read from the loader's test record.

    Notes
    -----
    u is the pump voltage and y the lower-tank level sensor, both in V; Ts = 4 s. The
    benchmark's figure of merit is the free-run simulation RMSE on the test record over
    all 1024 samples; ``nonlinear-benchmarks`` 1.0.1 skips the first ``n_init = 50``.

    References
    ----------
    M. Schoukens, P. Mattsson, T. Wigren, J.-P. Noël, "Cascaded tanks benchmark
    combining soft and hard nonlinearities", Workshop on Nonlinear System Identification
    Benchmarks (2016); data doi 10.4121/12960104.
    """
    try:
        import nonlinear_benchmarks as nb
    except ImportError as err:  # an optional peer: say how to get it
        raise ImportError(
            "load_cascaded_tanks needs nonlinear-benchmarks: pip install nlsysid[peers]"
        ) from err
    if dir_placement is not None:
        placement: Path | None = Path(dir_placement)
        lay = placement / "Cascaded_Tanks" / "CascadedTanksFiles" / "dataBenchmark.mat"  # type: ignore[operator]
        if not lay.is_file():
            raise DataUnavailableError(
                f"{lay} not found: dir_placement must hold Cascaded_Tanks/"
                "CascadedTanksFiles/dataBenchmark.mat (see build_cascaded_tanks_copy)"
            )
    elif offline:
        placement = build_cascaded_tanks_copy(data_dir, cache_dir)
    else:
        placement = None
    train_io, test_io = nb.Cascaded_Tanks(
        dir_placement=None if placement is None else str(placement),
        force_download=force_download,
        atleast_2d=True,
    )
    ts = float(train_io.sampling_time)
    n_init = int(test_io.state_initialization_window_length or 0)
    source = str(placement) if placement is not None else "download"

    def traj(io: Any, which: str) -> Trajectory:
        u = np.asarray(io.u, dtype=float)
        y = np.asarray(io.y, dtype=float)
        return Trajectory(
            t=ts * np.arange(len(y)),
            u=u,
            y=y,
            name=f"cascaded_tanks_{which}",
            meta={
                "benchmark": "cascaded_tanks",
                "record": which,
                "source": source,
                "input_names": ["u"],
                "output_names": ["y"],
                "units": {"t": "s", "u": "V", "y": "V"},
                "n_init": n_init if which == "test" else 0,
            },
        )

    return BenchmarkData(
        train=traj(train_io, "estimation"),
        test=traj(test_io, "test"),
        n_init=n_init,
        sampling_time=ts,
        source=source,
    )
