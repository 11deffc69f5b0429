"""Measured data in: CSV files, the Cascaded Tanks benchmark and DaISy records.

* :mod:`~nlsysid.io.delimited` — :func:`read_csv` / :func:`write_csv`: any delimited
  text file with a header row as a :class:`~nlsysid.data.Trajectory`, every defect an
  error that names the line or the column.
* :mod:`~nlsysid.io.benchmarks` — :func:`load_cascaded_tanks`: the Cascaded Tanks
  benchmark through the ``nonlinear-benchmarks`` loader, offline from the shared CSV.
* :mod:`~nlsysid.io.daisy` — :func:`read_daisy_cstr`: DaISy 98-002.
* :mod:`~nlsysid.io.shared` — where data live: the repository, the shared data folder
  (``$NLSYSID_SHARED_DATA``) and the offline-copy cache (``$NLSYSID_CACHE_DIR``).
* :mod:`~nlsysid.io.errors` — :class:`DataFormatError`, :class:`DataUnavailableError`.
"""

from __future__ import annotations

from nlsysid.io.benchmarks import (
    CASCADED_TANKS_CSV,
    CASCADED_TANKS_N,
    BenchmarkData,
    build_cascaded_tanks_copy,
    cascaded_tanks_csv,
    load_cascaded_tanks,
    read_cascaded_tanks_csv,
)
from nlsysid.io.daisy import (
    DAISY_CSTR_COLUMNS,
    DAISY_CSTR_DAT,
    daisy_cstr_file,
    read_daisy_cstr,
)
from nlsysid.io.delimited import read_csv, write_csv
from nlsysid.io.errors import DataFormatError, DataUnavailableError
from nlsysid.io.shared import (
    CACHE_ENV,
    SHARED_DATA_ENV,
    default_cache_dir,
    replication_dir,
    repo_root,
    shared_data_dir,
)

__all__ = [
    "CACHE_ENV",
    "CASCADED_TANKS_CSV",
    "CASCADED_TANKS_N",
    "DAISY_CSTR_COLUMNS",
    "DAISY_CSTR_DAT",
    "SHARED_DATA_ENV",
    "BenchmarkData",
    "DataFormatError",
    "DataUnavailableError",
    "build_cascaded_tanks_copy",
    "cascaded_tanks_csv",
    "daisy_cstr_file",
    "default_cache_dir",
    "load_cascaded_tanks",
    "read_cascaded_tanks_csv",
    "read_csv",
    "read_daisy_cstr",
    "replication_dir",
    "repo_root",
    "shared_data_dir",
    "write_csv",
]
