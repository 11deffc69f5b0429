"""DaISy data sets (the KU Leuven Database for the Identification of Systems).

DaISy 98-002 is J. Espinosa's simulation of the Morningred CSTR; its shared copy is
``<shared data>/daisy_cstr/cstr.dat``.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from nlsysid.data import Trajectory
from nlsysid.io.delimited import check_time
from nlsysid.io.errors import DataFormatError
from nlsysid.io.shared import shared_file

#: the shared copy of DaISy 98-002 (J. Espinosa's simulation of the Morningred CSTR)
DAISY_CSTR_DAT = Path("daisy_cstr") / "cstr.dat"
#: its columns: time [min], coolant flow qc [l/min], Ca [mol/l], T [K]
DAISY_CSTR_COLUMNS = ("time", "qc", "Ca", "T")


def daisy_cstr_file(data_dir: str | os.PathLike[str] | None = None) -> Path:
    """Path of the shared DaISy 98-002 CSTR file (``daisy_cstr/cstr.dat``);
    :class:`DataUnavailableError` if absent.

    Parameters
    ----------
    data_dir : path-like, optional
        The shared data folder (default :func:`shared_data_dir`), or the ``.dat`` itself.
    """
    return shared_file(data_dir, DAISY_CSTR_DAT, "DaISy CSTR")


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
    check_time(path, data[:, 0], line_nos, "time", require_uniform=True, rtol=1e-6)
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
