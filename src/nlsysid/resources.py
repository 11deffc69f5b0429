"""The files the package ships: the Hydra config tree and the paper's printed numbers.

In a checkout they are the top-level ``conf/`` and ``replication/*.yaml`` (what users and
developers edit); ``src/nlsysid/conf`` and ``src/nlsysid/_replication`` link to them, so an
editable install reads them in place and a built wheel carries copies (package data), and
``pip install .`` works from any directory.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def _package_path(*parts: str) -> Path:
    # a regular (not zipped) install: the resource is a file on disk; resolved, so that
    # a checkout names the files users edit (conf/, replication/), not the links
    return Path(str(files("nlsysid").joinpath(*parts))).resolve()


def checkout_root() -> Path | None:
    """The repository the package runs from (installed editable: ``<root>/src/nlsysid``),
    or None for an installed wheel (whose folders above may still be a checkout)."""
    package = _package_path()
    root = package.parents[1]
    if package.parent.name == "src" and (root / "pyproject.toml").is_file():
        return root
    return None


def conf_path() -> Path:
    """Where the Hydra config tree is (unchecked; :func:`conf_dir` checks it)."""
    return _package_path("conf")


def conf_dir() -> Path:
    """The Hydra config tree (``conf/``), checked to hold ``config.yaml``.

    Raises
    ------
    FileNotFoundError
        If the installed package lacks it (a broken install).
    """
    path = conf_path()
    if not (path / "config.yaml").is_file():
        raise FileNotFoundError(
            f"nlsysid: the config tree is not at {path} (config.yaml missing); "
            "reinstall the package (pip install .)"
        )
    return path


def paper_tables_file() -> Path:
    """The paper's printed Tables 4-6 (``replication/paper_tables.yaml``)."""
    return _package_path("_replication", "paper_tables.yaml")


def deviations_file() -> Path:
    """Every deviation from the paper, with its reason (``replication/deviations.yaml``)."""
    return _package_path("_replication", "deviations.yaml")
