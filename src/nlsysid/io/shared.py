"""Where data live: the repository, the shared data folder and the offline-copy cache.

The shared data folder is ``$NLSYSID_SHARED_DATA``, else ``<repo>/../shared/data``; the
offline copies of benchmarks are built under ``$NLSYSID_CACHE_DIR``, else a folder of the
system's temporary directory (never inside the repository).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from nlsysid.io.errors import DataUnavailableError
from nlsysid.resources import checkout_root

#: environment variable naming the shared data folder (default ``<repo>/../shared/data``)
SHARED_DATA_ENV = "NLSYSID_SHARED_DATA"
#: environment variable naming where offline benchmark copies are built
CACHE_ENV = "NLSYSID_CACHE_DIR"


def repo_root() -> Path | None:
    """The checkout the package runs from (an editable install), or None for an installed
    wheel (:func:`nlsysid.resources.checkout_root`)."""
    return checkout_root()


def _base() -> Path:
    """The checkout, else the working directory."""
    return checkout_root() or Path.cwd()


def replication_dir(name: str) -> Path:
    """``<repo>/replication/<name>`` (or ``./replication/<name>`` outside a checkout):
    where a study's command writes its committed results."""
    return _base() / "replication" / name


def shared_data_dir() -> Path:
    """The shared data folder: ``$NLSYSID_SHARED_DATA``, else ``<repo>/../shared/data``
    (else ``./../shared/data`` from the working directory). It may not exist."""
    env = os.environ.get(SHARED_DATA_ENV)
    if env:
        return Path(env).expanduser()
    base = _base()
    return (base / ".." / "shared" / "data").resolve()


def shared_file(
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
