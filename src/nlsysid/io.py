"""Measured data in: CSV files and the Cascaded Tanks benchmark as :class:`Trajectory`.

Two entry points:

* :func:`read_csv` — any delimited text file with a header row; the caller names the
  time, input, output and (when measured) state columns, or gives a uniform sample time
  when the file has no time column. Every defect is an error that names the line or the
  column: a missing column, a ragged row, a value that is not a number or is empty/NaN, a
  time stamp that repeats or goes backwards, a non-uniform sample time where one is
  required.
* :func:`load_cascaded_tanks` — the Cascaded Tanks benchmark (Schoukens, Mattsson, Wigren,
  Noël 2016) through the ``nonlinear-benchmarks`` package's loader. In normal use the
  loader downloads the data; offline (tests, CI) it is pointed at a copy built by
  :func:`build_cascaded_tanks_copy` from the shared CSV
  (``<repo>/../shared/data/cascaded_tanks/dataBenchmark.csv``, or the folder named by the
  environment variable ``NLSYSID_SHARED_DATA``), laid out exactly as the loader expects:
  ``D/Cascaded_Tanks/CascadedTanksFiles/dataBenchmark.mat`` (keys ``uEst, uVal, yEst,
  yVal`` as (1024, 1) arrays, ``Ts = [[4.0]]``) beside an (empty) placeholder
  ``D/Cascaded_Tanks/CascadedTanksFiles.zip``, loaded with ``dir_placement=D``. The copy
  lives in a cache or temporary folder, never in the repository.
"""

from __future__ import annotations

import csv
import hashlib
import math
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nlsysid.data import Trajectory

#: environment variable naming the shared data folder (default ``<repo>/../shared/data``)
SHARED_DATA_ENV = "NLSYSID_SHARED_DATA"
#: environment variable naming where offline benchmark copies are built
CACHE_ENV = "NLSYSID_CACHE_DIR"
#: the shared copy of the Cascaded Tanks benchmark, relative to the shared data folder
CASCADED_TANKS_CSV = Path("cascaded_tanks") / "dataBenchmark.csv"
#: samples per record of the Cascaded Tanks benchmark
CASCADED_TANKS_N = 1024
#: the shared copy of DaISy 98-002 (J. Espinosa's simulation of the Morningred CSTR)
DAISY_CSTR_DAT = Path("daisy_cstr") / "cstr.dat"
#: its columns: time [min], coolant flow qc [l/min], Ca [mol/l], T [K]
DAISY_CSTR_COLUMNS = ("time", "qc", "Ca", "T")


class DataFormatError(ValueError):
    """A data file cannot be read as a trajectory (the message names file, line, column)."""


class DataUnavailableError(FileNotFoundError):
    """A data set is not on this machine (the message says where it was looked for)."""


# ---------------------------------------------------------------------- CSV -> Trajectory


def _names(arg: str | Sequence[str] | None, what: str) -> list[str]:
    if arg is None:
        return []
    if isinstance(arg, str):
        return [arg]
    if not isinstance(arg, Iterable):
        raise TypeError(
            f"{what} columns must be given by name (str or a list of str), got {arg!r}"
        )
    names = list(arg)
    if not all(isinstance(n, str) for n in names):
        raise TypeError(f"{what} columns must be given by name (str), got {names!r}")
    return names


def read_csv(
    path: str | os.PathLike[str],
    *,
    inputs: str | Sequence[str],
    outputs: str | Sequence[str],
    time: str | None = None,
    states: str | Sequence[str] | None = None,
    dt: float | None = None,
    t0: float = 0.0,
    require_uniform: bool = False,
    uniform_rtol: float = 1e-6,
    delimiter: str = ",",
    comment: str = "#",
    name: str | None = None,
    meta: Mapping[str, Any] | None = None,
) -> Trajectory:
    """Read a delimited text file with a header row into a :class:`Trajectory`.

    Parameters
    ----------
    path : path-like
        The file. Its first non-blank, non-comment line is the header (column names,
        optionally quoted); every further non-blank line is one sample.
    inputs, outputs : str or sequence of str
        Names of the input and output columns (in this order in ``u`` and ``y``).
    time : str, optional
        Name of the time column; its values must strictly increase. Give either ``time``
        or ``dt``.
    states : str or sequence of str, optional
        Names of measured state columns (``x``); None for input/output data.
    dt : float, optional
        Uniform sample time when the file has no time column: ``t = t0 + k dt``.
    t0 : float
        First time stamp with ``dt``.
    require_uniform : bool
        With ``time``: error unless the sample time is uniform (to ``uniform_rtol``);
        the identifiers that work on a fixed grid (NARX, discrete models) need this.
    uniform_rtol : float
        Relative tolerance of the uniformity check.
    delimiter : str
        Field separator (``","``; ``";"`` or ``"\\t"`` for other exports).
    comment : str
        Lines starting with it are skipped (empty string: none are).
    name, meta :
        Label and provenance of the trajectory (``meta`` gains ``source`` and the column
        names).

    Returns
    -------
    Trajectory
        ``t (N,)``, ``u (N, n_u)``, ``y (N, n_y)``, ``x (N, n_x)`` or None.

    Raises
    ------
    DataFormatError
        A missing column, a ragged row, a missing/non-numeric/NaN value, a repeated or
        decreasing time stamp, a non-uniform sample time where one is required, or
        neither/both of ``time`` and ``dt``. The message names the line (1-based, as an
        editor counts) and the column.
    FileNotFoundError
        If ``path`` does not exist.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "run.csv"
    >>> _ = p.write_text("time,pump,level\\n0,1.0,0.0\\n1,1.0,0.5\\n2,0.0,0.8\\n")
    >>> traj = read_csv(p, time="time", inputs="pump", outputs="level")
    >>> traj.u.shape, traj.y[:, 0].tolist(), traj.dt
    ((3, 1), [0.0, 0.5, 0.8], 1.0)
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    if (time is None) == (dt is None):
        raise DataFormatError(
            f"{path}: give exactly one of time= (a time column) or dt= (a uniform sample "
            f"time), got time={time!r}, dt={dt!r}"
        )
    if dt is not None and not (
        isinstance(dt, int | float) and math.isfinite(dt) and dt > 0
    ):
        raise DataFormatError(
            f"{path}: dt must be a positive finite number, got {dt!r}"
        )
    cols = {
        "input": _names(inputs, "input"),
        "output": _names(outputs, "output"),
        "state": _names(states, "state"),
    }
    if not cols["input"] or not cols["output"]:
        raise DataFormatError(f"{path}: name at least one input and one output column")
    # a column may be both an output and a state (y = x_i); otherwise each is used once
    used = cols["input"] + sorted(set(cols["output"]) | set(cols["state"]))
    used += [time] if time else []
    dupes = sorted({c for c in used if used.count(c) > 1})
    dupes += [c for g in cols.values() for c in set(g) if g.count(c) > 1]
    if dupes:
        raise DataFormatError(
            f"{path}: column(s) {sorted(set(dupes))} requested more than once"
        )
    wanted = list(dict.fromkeys(used))

    header, header_line, rows = _read_rows(path, delimiter, comment)
    index: dict[str, int] = {}
    for i, h in enumerate(header):
        if h in index and h in wanted:
            raise DataFormatError(
                f"{path}, line {header_line}: column {h!r} appears twice in the header "
                f"(fields {index[h] + 1} and {i + 1})"
            )
        index.setdefault(h, i)
    missing = [c for c in wanted if c not in index]
    if missing:
        have = [h for h in header if h]
        raise DataFormatError(
            f"{path}, line {header_line}: missing column(s) {missing}; the header has "
            f"{have}"
        )
    if not rows:
        raise DataFormatError(
            f"{path}: no data rows after the header (line {header_line})"
        )

    n_fields = len(header)
    values = {c: np.empty(len(rows)) for c in wanted}
    for k, (line_no, fields) in enumerate(rows):
        if len(fields) != n_fields:
            raise DataFormatError(
                f"{path}, line {line_no}: ragged row with {len(fields)} fields, the "
                f"header (line {header_line}) has {n_fields}"
            )
        for c in wanted:
            raw = fields[index[c]].strip()
            if raw == "":
                raise DataFormatError(
                    f"{path}, line {line_no}, column {c!r}: missing value (empty field)"
                )
            try:
                v = float(raw)
            except ValueError:
                raise DataFormatError(
                    f"{path}, line {line_no}, column {c!r}: {raw!r} is not a number"
                ) from None
            if not math.isfinite(v):
                raise DataFormatError(
                    f"{path}, line {line_no}, column {c!r}: non-finite value {raw!r} "
                    "(NaN or inf)"
                )
            values[c][k] = v

    line_nos = [ln for ln, _ in rows]
    if time is not None:
        t = values[time]
        _check_time(path, t, line_nos, time, require_uniform, uniform_rtol)
    else:
        t = t0 + float(dt) * np.arange(len(rows))  # type: ignore[arg-type]

    def stack(group: list[str]) -> NDArray | None:
        if not group:
            return None
        return np.column_stack([values[c] for c in group])

    info = dict(meta or {})
    info.update(
        {
            "source": str(path),
            "time_column": time,
            "input_names": cols["input"],
            "output_names": cols["output"],
            "state_names": cols["state"] or None,
        }
    )
    return Trajectory(
        t=t,
        u=stack(cols["input"]),  # type: ignore[arg-type]
        y=stack(cols["output"]),  # type: ignore[arg-type]
        x=stack(cols["state"]),
        name=name if name is not None else path.stem,
        meta=info,
    )


def _read_rows(
    path: Path, delimiter: str, comment: str
) -> tuple[list[str], int, list[tuple[int, list[str]]]]:
    """Header (stripped names), its line number, and ``(line number, fields)`` rows."""
    header: list[str] | None = None
    header_line = 0
    rows: list[tuple[int, list[str]]] = []
    with path.open(newline="", encoding="utf-8-sig") as fh:
        reader = csv.reader(fh, delimiter=delimiter, skipinitialspace=True)
        try:
            for fields in reader:
                line_no = reader.line_num
                if not fields or all(f.strip() == "" for f in fields):
                    continue  # blank line
                if comment and fields[0].lstrip().startswith(comment):
                    continue
                if header is None:
                    header = [f.strip() for f in fields]
                    header_line = line_no
                else:
                    rows.append((line_no, fields))
        except csv.Error as err:
            raise DataFormatError(f"{path}, line {reader.line_num}: {err}") from None
        except UnicodeDecodeError:
            # the stream's error counts from its current chunk: decode the whole file
            # again to find the byte, and the line it is on
            raw = path.read_bytes()
            NEWLINE = b"\n"
            try:
                raw.decode("utf-8-sig")
                at, reason = 0, "undecodable byte"
            except UnicodeDecodeError as whole:
                at, reason = whole.start, whole.reason
            raise DataFormatError(
                f"{path}, line {raw[:at].count(NEWLINE) + 1}: not UTF-8 text ({reason} "
                f"at byte {at}); save the file as UTF-8"
            ) from None
    if header is None:
        raise DataFormatError(f"{path}: empty file (no header row)")
    return header, header_line, rows


def _check_time(
    path: Path,
    t: NDArray,
    line_nos: list[int],
    col: str,
    require_uniform: bool,
    rtol: float,
) -> None:
    d = np.diff(t)
    bad = np.flatnonzero(d <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        kind = "duplicated" if d[k - 1] == 0 else "decreasing (non-monotone)"
        raise DataFormatError(
            f"{path}, line {line_nos[k]}, column {col!r}: {kind} time {t[k]:g} after "
            f"{t[k - 1]:g} on line {line_nos[k - 1]}; time must strictly increase"
        )
    if require_uniform and d.size > 1:
        off = np.flatnonzero(np.abs(d - d[0]) > rtol * abs(d[0]))
        if off.size:
            k = int(off[0]) + 1
            raise DataFormatError(
                f"{path}, line {line_nos[k]}, column {col!r}: non-uniform sample time: "
                f"step {d[k - 1]:g} (from line {line_nos[k - 1]}) differs from the first "
                f"step {d[0]:g}; a uniform grid is required"
            )


def write_csv(
    trajectory: Trajectory,
    path: str | os.PathLike[str],
    *,
    names: Mapping[str, Sequence[str]] | None = None,
    time: str = "t",
) -> Path:
    """Write a trajectory as CSV (columns ``t, u*, x*, y*`` or the given names).

    The inverse of :func:`read_csv` (``names`` maps ``"u"``, ``"x"``, ``"y"`` to column
    names); floats are written with 17 significant digits, so a round trip is exact.
    """
    path = Path(path)
    names = dict(names or {})
    header = [time]
    blocks = [trajectory.t[:, None]]
    for key in ("u", "x", "y"):
        arr = getattr(trajectory, key)
        if arr is None:
            continue
        labels = list(names.get(key) or [f"{key}{i}" for i in range(arr.shape[1])])
        if len(labels) != arr.shape[1]:
            raise ValueError(f"{len(labels)} names for {arr.shape[1]} {key} columns")
        header += labels
        blocks.append(arr)
    data = np.hstack(blocks)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for row in data:
            w.writerow([repr(float(v)) for v in row])
    return path


# ---------------------------------------------------------------------- shared data


def repo_root() -> Path | None:
    """The repository root (the folder holding ``pyproject.toml`` above this module), or
    None when the package is installed outside a checkout."""
    for p in Path(__file__).resolve().parents:
        if (p / "pyproject.toml").is_file() and (p / "src" / "nlsysid").is_dir():
            return p
    return None


def replication_dir(name: str) -> Path:
    """``<repo>/replication/<name>`` (or ``./replication/<name>`` outside a checkout):
    where a study's command writes its committed results."""
    root = repo_root()
    return (root if root is not None else Path.cwd()) / "replication" / name


def shared_data_dir() -> Path:
    """The shared data folder: ``$NLSYSID_SHARED_DATA``, else ``<repo>/../shared/data``
    (else ``./../shared/data`` from the working directory). It may not exist."""
    env = os.environ.get(SHARED_DATA_ENV)
    if env:
        return Path(env).expanduser()
    root = repo_root()
    base = root if root is not None else Path.cwd()
    return (base / ".." / "shared" / "data").resolve()


def _shared_file(
    data_dir: str | os.PathLike[str] | None, relative: Path, what: str
) -> Path:
    """``relative`` in the shared data folder (``data_dir``, default
    :func:`shared_data_dir`), or ``data_dir`` itself when it names a file of that
    suffix; :class:`DataUnavailableError` if absent."""
    base = Path(data_dir) if data_dir is not None else shared_data_dir()
    path = base if base.suffix.lower() == relative.suffix else base / relative
    if not path.is_file():
        raise DataUnavailableError(
            f"{what} data not found at {path} (set {SHARED_DATA_ENV} to the "
            "shared data folder, or pass data_dir=)"
        )
    return path


def cascaded_tanks_csv(data_dir: str | os.PathLike[str] | None = None) -> Path:
    """Path of the shared Cascaded Tanks CSV; :class:`DataUnavailableError` if absent.

    Parameters
    ----------
    data_dir : path-like, optional
        The shared data folder (default :func:`shared_data_dir`), or the CSV itself.
    """
    return _shared_file(data_dir, CASCADED_TANKS_CSV, "Cascaded Tanks")


def daisy_cstr_file(data_dir: str | os.PathLike[str] | None = None) -> Path:
    """Path of the shared DaISy 98-002 CSTR file (``daisy_cstr/cstr.dat``);
    :class:`DataUnavailableError` if absent.

    Parameters
    ----------
    data_dir : path-like, optional
        The shared data folder (default :func:`shared_data_dir`), or the ``.dat`` itself.
    """
    return _shared_file(data_dir, DAISY_CSTR_DAT, "DaISy CSTR")


def read_daisy_cstr(path: str | os.PathLike[str]) -> Trajectory:
    """Read DaISy data set 98-002, a simulated CSTR (Espinosa; Morningred et al. 1990).

    The file has one sample per line, four whitespace-separated numbers: time [min],
    coolant flow ``qc`` [l/min], ``Ca`` [mol/l] and ``T`` [K] (its ``cstr.txt``), on a
    uniform grid (Ts = 0.1 min). The simulated states are returned as ``x`` (``Ca``,
    ``T``), ``T`` as the output ``y`` (the CSTR plant's output) and ``qc`` as ``u``, time
    stamps as in the file.

    Raises
    ------
    DataFormatError
        A line without four numbers (named with its line), a non-finite value, or a time
        column that does not increase uniformly.
    """
    path = Path(path)
    rows, line_nos = [], []
    with path.open(encoding="utf-8") as fh:
        for line_no, line in enumerate(fh, start=1):
            fields = line.split()
            if not fields:
                continue
            if len(fields) != len(DAISY_CSTR_COLUMNS):
                raise DataFormatError(
                    f"{path}, line {line_no}: {len(fields)} fields, expected "
                    f"{len(DAISY_CSTR_COLUMNS)} ({', '.join(DAISY_CSTR_COLUMNS)})"
                )
            try:
                values = [float(f) for f in fields]
            except ValueError:
                raise DataFormatError(
                    f"{path}, line {line_no}: not a number in {line.strip()!r}"
                ) from None
            if not all(math.isfinite(v) for v in values):
                bad = DAISY_CSTR_COLUMNS[
                    [math.isfinite(v) for v in values].index(False)
                ]
                raise DataFormatError(f"{path}, line {line_no}: {bad} is not finite")
            rows.append(values)
            line_nos.append(line_no)
    if len(rows) < 2:
        raise DataFormatError(f"{path}: {len(rows)} samples, need at least 2")
    data = np.asarray(rows)
    _check_time(path, data[:, 0], line_nos, "time", require_uniform=True, rtol=1e-6)
    return Trajectory(
        t=data[:, 0],
        u=data[:, 1:2],
        x=data[:, 2:4],
        y=data[:, 3:4],
        name="daisy_cstr",
        meta={
            "source": "DaISy 98-002 (J. Espinosa, KU Leuven): simulated CSTR",
            "file": str(path),
            "columns": DAISY_CSTR_COLUMNS,
        },
    )


def read_cascaded_tanks_csv(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The shared ``dataBenchmark.csv``: columns ``uEst, uVal, yEst, yVal`` (1024 rows)
    and ``Ts`` on the first row only. Returns ``{"uEst": (1024,), ..., "Ts": 4.0}``."""
    path = Path(path)
    header, header_line, rows = _read_rows(path, ",", "")
    keys = ("uEst", "uVal", "yEst", "yVal")
    missing = [k for k in (*keys, "Ts") if k not in header]
    if missing:
        raise DataFormatError(
            f"{path}, line {header_line}: missing column(s) {missing}; header {header}"
        )
    out: dict[str, Any] = {k: np.empty(len(rows)) for k in keys}
    ts_raw = ""
    for k, (line_no, fields) in enumerate(rows):
        if len(fields) != len(header):
            raise DataFormatError(
                f"{path}, line {line_no}: ragged row with {len(fields)} fields, the "
                f"header has {len(header)}"
            )
        for key in keys:
            raw = fields[header.index(key)].strip()
            try:
                v = float(raw)
            except ValueError:
                raise DataFormatError(
                    f"{path}, line {line_no}, column {key!r}: {raw!r} is not a number"
                ) from None
            if not math.isfinite(v):
                raise DataFormatError(
                    f"{path}, line {line_no}, column {key!r}: {raw!r} is not a finite "
                    "number"
                )
            out[key][k] = v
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


def default_cache_dir() -> Path:
    """Where offline benchmark copies are built: ``$NLSYSID_CACHE_DIR``, else a folder
    under the system temporary directory (never inside the repository)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    return (
        Path(tempfile.gettempdir())
        / f"nlsysid-cache-{os.getuid() if hasattr(os, 'getuid') else 'u'}"
    )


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


# ---------------------------------------------------------------------- benchmark loader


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
