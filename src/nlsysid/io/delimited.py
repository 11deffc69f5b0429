"""Delimited text files (CSV) <-> :class:`Trajectory`, with errors that name the line.

:func:`read_csv` reads any delimited text file with a header row; the caller names the
time, input, output and (when measured) state columns, or gives a uniform sample time
when the file has no time column. Every defect is an error that names the line or the
column: a missing column, a ragged row, a value that is not a number or is empty/NaN, a
time stamp that repeats or goes backwards, a non-uniform sample time where one is
required. The field separator is detected from the header line (``,``, ``;`` or tab;
:func:`sniff_delimiter`) unless given. :func:`write_csv` is its inverse.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nlsysid.data import Trajectory
from nlsysid.io.errors import DataFormatError

#: one data row: its line number (1-based) and its fields
Row = tuple[int, list[str]]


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
    delimiter: str | None = None,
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
    delimiter : str, optional
        Field separator (``","``, or ``";"`` / ``"\\t"`` for other exports). None
        (default): detected from the header line (:func:`sniff_delimiter`).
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
    _check_time_or_dt(path, time, dt)
    cols = {
        "input": _names(inputs, "input"),
        "output": _names(outputs, "output"),
        "state": _names(states, "state"),
    }
    wanted = _wanted_columns(path, cols, time)
    header, header_line, rows, index = _read_header(path, delimiter, comment, wanted)
    if not rows:
        raise DataFormatError(
            f"{path}: no data rows after the header (line {header_line})"
        )
    values = _parse_columns(path, rows, (header_line, len(header)), index, wanted)
    line_nos = [ln for ln, _ in rows]
    if time is not None:
        t = values[time]
        check_time(path, t, line_nos, time, require_uniform, uniform_rtol)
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


#: the field separators :func:`sniff_delimiter` chooses from, the preferred first
DELIMITERS = (",", ";", "\t")


def _header_text(path: Path, comment: str) -> str:
    """The raw header line: the first non-blank, non-comment line ("" if none, or if the
    file is not UTF-8; :func:`read_rows` then reports the defect)."""
    try:
        with path.open(encoding="utf-8-sig") as fh:
            for line in fh:
                if line.strip() and not (comment and line.lstrip().startswith(comment)):
                    return line
    except UnicodeDecodeError:
        pass
    return ""


def _split(line: str, delimiter: str) -> list[str]:
    fields = next(csv.reader([line], delimiter=delimiter, skipinitialspace=True), [])
    return [f.strip() for f in fields]


def sniff_delimiter(
    path: str | os.PathLike[str], comment: str = "#", wanted: Sequence[str] = ()
) -> str:
    """The field separator of ``path``'s header line, one of :data:`DELIMITERS`.

    The first separator that splits the header into all ``wanted`` column names (``,``
    first, so a comma-separated file always reads as one); else :class:`csv.Sniffer`'s
    guess over the header line among them; else ``","``.
    """
    line = _header_text(Path(path), comment)
    for d in DELIMITERS:
        if wanted and set(wanted) <= set(_split(line, d)):
            return d
    try:
        return csv.Sniffer().sniff(line, delimiters="".join(DELIMITERS)).delimiter
    except csv.Error:
        return ","


def _delimiter_hint(
    path: Path, comment: str, wanted: Sequence[str], used: str, given: bool
) -> str:
    """What to do about a header without the wanted columns: the separator used, and
    another that would find them."""
    how = "given" if given else "detected"
    hint = f"(fields split at {used!r}, the delimiter {how};"
    line = _header_text(path, comment)
    better = [
        d for d in DELIMITERS if d != used and set(wanted) <= set(_split(line, d))
    ]
    if better:
        d = better[0]
        return f"{hint} the header has them split at {d!r}: pass delimiter={d!r})"
    return f"{hint} check the names against the header, or pass the file's delimiter=)"


def _read_header(
    path: Path, delimiter: str | None, comment: str, wanted: list[str]
) -> tuple[list[str], int, list[Row], dict[str, int]]:
    """:func:`read_rows` with the delimiter given or detected, and the field index of
    every wanted column; a missing column's message names the delimiter used."""
    given = delimiter is not None
    if delimiter is None:
        delimiter = sniff_delimiter(path, comment, wanted)
    header, header_line, rows = read_rows(path, delimiter, comment)
    try:
        index = _header_index(path, header, header_line, wanted)
    except DataFormatError as err:
        hint = _delimiter_hint(path, comment, wanted, delimiter, given)
        raise DataFormatError(f"{err} {hint}") from None
    return header, header_line, rows, index


def _check_time_or_dt(path: Path, time: str | None, dt: float | None) -> None:
    """Exactly one of a time column and a (positive, finite) uniform sample time."""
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


def _wanted_columns(
    path: Path, cols: dict[str, list[str]], time: str | None
) -> list[str]:
    """The columns to read, each once, in the order ``u``, ``y`` and ``x``, time."""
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
    return list(dict.fromkeys(used))


def _header_index(
    path: Path, header: list[str], header_line: int, wanted: list[str]
) -> dict[str, int]:
    """Field index of every header name; a wanted column must appear exactly once."""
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
    return index


def _parse_columns(
    path: Path,
    rows: list[Row],
    header: tuple[int, int],
    index: dict[str, int],
    wanted: list[str],
) -> dict[str, NDArray]:
    """The wanted columns as float arrays; ``header`` is (its line, its field count)."""
    header_line, n_fields = header
    values = {c: np.empty(len(rows)) for c in wanted}
    for k, (line_no, fields) in enumerate(rows):
        check_row_length(path, line_no, fields, n_fields, f" (line {header_line})")
        for c in wanted:
            raw = fields[index[c]].strip()
            if raw == "":
                raise DataFormatError(
                    f"{path}, line {line_no}, column {c!r}: missing value (empty field)"
                )
            values[c][k] = parse_number(
                path, line_no, c, raw, f"non-finite value {raw!r} (NaN or inf)"
            )
    return values


def check_row_length(
    path: Path, line_no: int, fields: list[str], n_fields: int, where: str = ""
) -> None:
    """A row has as many fields as the header (``where`` says where the header is)."""
    if len(fields) != n_fields:
        raise DataFormatError(
            f"{path}, line {line_no}: ragged row with {len(fields)} fields, the "
            f"header{where} has {n_fields}"
        )


def parse_number(path: Path, line_no: int, col: str, raw: str, nonfinite: str) -> float:
    """``raw`` as a finite float; else an error naming the line and the column
    (``nonfinite`` is the message for NaN or inf)."""
    try:
        v = float(raw)
    except ValueError:
        raise DataFormatError(
            f"{path}, line {line_no}, column {col!r}: {raw!r} is not a number"
        ) from None
    if not math.isfinite(v):
        raise DataFormatError(f"{path}, line {line_no}, column {col!r}: {nonfinite}")
    return v


def read_rows(
    path: Path, delimiter: str, comment: str
) -> tuple[list[str], int, list[Row]]:
    """Header (stripped names), its line number, and ``(line number, fields)`` rows."""
    header: list[str] | None = None
    header_line = 0
    rows: list[Row] = []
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


def check_time(
    path: Path,
    t: NDArray,
    line_nos: list[int],
    col: str,
    require_uniform: bool,
    rtol: float,
) -> None:
    """Time stamps strictly increase (and, if required, uniformly to ``rtol``); the
    error names the line of the first offending sample."""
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
