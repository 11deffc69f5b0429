"""File locks that let several processes share one SQLite MLflow store.

Two kinds of lock, both POSIX record locks (``fcntl.lockf``) on one file beside the
database, ``<db>.lock``:

* the **schema lock** (byte 0): held while a process opens the store for the first time
  (MLflow creates and migrates the schema then) and while a sweep renames an early
  migrated store into place (:class:`hydra_plugins.nlsysid_sweeper._store._EarlyStore`),
  so that two sweeps started at once on a new store do not both create its tables;
* a **job claim** (one byte per job key, at an offset taken from the key): held by the
  process that runs the job, from the resume lookup until its run is closed
  (:class:`nlsysid.tracking.MLflowTracker`). Another sweep that reaches the same job
  waits for the claim and then finds the run finished, so no job runs twice, and a
  RUNNING run whose claim is free is known to be an orphan (its process is gone).

The kernel drops a process's record locks when it exits, however it exits (``kill -9``,
``scancel``), so a lock is never left stale. Record locks belong to a process, and
closing *any* descriptor of the file drops all of that process's locks on it, so each
process keeps one descriptor per lock file open (:func:`_descriptor`) and never closes
it; a process holds at most one job claim at a time (one job at a time). The locks hold
between processes of one machine (or a network file system with working locks, on
which SQLite itself is not safe: use a tracking server there).
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
from collections.abc import Callable, Iterator
from pathlib import Path

#: lock file -> this process's descriptor of it (kept open: see the module docstring)
_FDS: dict[tuple[int, Path], int] = {}
#: lock file -> the offset of the job claim this process holds on it
_CLAIMS: dict[tuple[int, Path], int] = {}


def sqlite_path(uri: str) -> Path | None:
    """The database file of a ``sqlite:///`` URI, else None (a server store)."""
    prefix = "sqlite:///"
    if not isinstance(uri, str) or not uri.startswith(prefix):
        return None
    return Path(uri[len(prefix) :])


def lock_file(db: Path) -> Path:
    """The lock file of the store ``db``."""
    return db.with_name(db.name + ".lock")


def _descriptor(path: Path) -> int:
    # keyed by pid too: a forked child must not use its parent's entry (its locks are
    # its own, but closing nothing keeps the parent's safe either way)
    entry = (os.getpid(), path)
    if entry not in _FDS:
        _FDS[entry] = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    return _FDS[entry]


@contextlib.contextmanager
def schema_lock(db: Path | None) -> Iterator[None]:
    """Hold the store's schema lock (a no-op for ``db=None``, a server store)."""
    if db is None or not db.parent.is_dir():  # (no directory: opening the store fails)
        yield
        return
    fd = _descriptor(lock_file(db))
    fcntl.lockf(fd, fcntl.LOCK_EX, 1, 0)
    try:
        yield
    finally:
        fcntl.lockf(fd, fcntl.LOCK_UN, 1, 0)


def _offset(key: str) -> int:
    # bytes from 1 up (0 is the schema lock); 2**62 keeps it inside off_t
    return 1 + int.from_bytes(hashlib.sha256(key.encode()).digest()[:8]) % 2**62


def claim(db: Path, key: str, on_wait: Callable[[], None] | None = None) -> bool:
    """Claim the job ``key`` of the store ``db`` for this process.

    Releases any claim this process still holds on the store first (a job that ended
    without closing a run). Returns at once if the job is free, True; otherwise calls
    ``on_wait``, waits until the process that holds it closes its run or dies, and
    returns False.
    """
    path = lock_file(db)
    release(db)
    fd = _descriptor(path)
    offset = _offset(key)
    free = True
    try:
        fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB, 1, offset)
    except OSError:
        free = False
        if on_wait is not None:
            on_wait()
        fcntl.lockf(fd, fcntl.LOCK_EX, 1, offset)
    _CLAIMS[(os.getpid(), path)] = offset
    return free


def release(db: Path) -> None:
    """Release this process's job claim on the store ``db``, if it holds one."""
    path = lock_file(db)
    offset = _CLAIMS.pop((os.getpid(), path), None)
    if offset is not None:
        fcntl.lockf(_descriptor(path), fcntl.LOCK_UN, 1, offset)
