"""Checks of the commands' output paths before any work.

A command that computes for minutes and then cannot write its result (``--csv`` to a
path under a file, ``--out`` naming a file) should say so at once, in one line: these
checks look at the path without creating anything.
"""

from __future__ import annotations

import os
from pathlib import Path


def _first_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists."""
    path = path.absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def unwritable(path: Path, *, directory: bool) -> str | None:
    """Why ``path`` cannot be written (as a directory, or as a file whose folders are
    created as needed), or None if it can.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.NamedTemporaryFile() as f:
    ...     why = unwritable(Path(f.name) / "table.csv", directory=False)
    >>> why.endswith("is a file, not a folder")
    True
    """
    target = path if directory else path.parent
    if path.exists() and path.is_dir() != directory:
        return f"{path} is a {'file' if directory else 'folder'}"
    base = _first_existing(target)
    if not base.is_dir():
        return f"{base} is a file, not a folder"
    if not os.access(base, os.W_OK | os.X_OK):
        return f"{base} is not writable"
    if path.exists() and not os.access(path, os.W_OK):
        return f"{path} is not writable"
    return None
