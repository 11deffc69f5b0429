"""A real ``mlflow server`` for the tests that track through one (not a test module).

One way to start it, wait for ``/health`` and stop it with everything it started, shared by
the tracking, outage and browser tests.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Callable
from pathlib import Path

MLFLOW = Path(sys.executable).with_name("mlflow")


def free_port() -> int:
    """A TCP port nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def get(url: str) -> bytes | None:
    """The body at ``url``, or None when nothing answers."""
    try:
        with urllib.request.urlopen(url, timeout=2) as r:
            return r.read()
    except OSError:
        return None


def wait_for(ready: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll ``ready`` until it is true; AssertionError naming ``what`` after ``timeout``."""
    deadline = time.monotonic() + timeout
    while not ready():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.25)


def stop(proc: subprocess.Popen, *, hard: bool = False) -> None:
    """End a process started in its own session, and all it started (``hard``: SIGKILL,
    as a crash would)."""
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL if hard else signal.SIGTERM)
    try:
        proc.wait(20)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(20)


def start(
    db: Path,
    log: Path,
    *,
    port: int | None = None,
    artifacts: Path | None = None,
    timeout: float = 120,
) -> tuple[subprocess.Popen, str]:
    """Start ``mlflow server`` on the SQLite store ``db`` (output appended to ``log``) and
    return it with its URL once ``/health`` answers; stopped, with the log in the error,
    when it exits or does not answer within ``timeout`` seconds."""
    port = free_port() if port is None else port
    url = f"http://127.0.0.1:{port}"
    cmd = [str(MLFLOW), "server", "--backend-store-uri", f"sqlite:///{db}"]
    if artifacts is not None:
        cmd += ["--artifacts-destination", str(artifacts)]
    cmd += ["--host", "127.0.0.1", "--port", str(port), "--workers", "1"]
    with log.open("a") as out:
        # its own session: its workers are stopped with it
        proc = subprocess.Popen(
            cmd, stdout=out, stderr=subprocess.STDOUT, start_new_session=True
        )

    def up() -> bool:
        if proc.poll() is not None:
            raise AssertionError("mlflow server exited:\n" + log.read_text())
        return get(f"{url}/health") is not None

    try:
        wait_for(up, timeout, "mlflow server")
    except AssertionError as e:
        stop(proc, hard=True)
        raise AssertionError(f"{e}\n{log.read_text()}") from None
    return proc, url


@contextlib.contextmanager
def running(db: Path, log: Path, **kw):
    """:func:`start` as a context manager: yields the URL, stops the server after."""
    proc, url = start(db, log, **kw)
    try:
        yield url
    finally:
        stop(proc)
