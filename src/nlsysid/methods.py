"""Method registry: ``names()`` and ``get(name, **hyperparameters)``.

Imports are lazy so that, e.g., torch is loaded only when N3ARX is asked for.
"""

from __future__ import annotations

import importlib
from typing import Any

from nlsysid.identify.base import Identifier

#: registry name -> "module:Class"
METHODS: dict[str, str] = {
    "ksindyc": "nlsysid.identify.ksindyc:KSINDYc",
    "sindyc": "nlsysid.identify.sindyc:SINDYc",
    "nl2sq": "nlsysid.identify.nl2sq:NL2SQ",
    "n3arx": "nlsysid.identify.n3arx:N3ARX",
    "arx": "nlsysid.identify.arx:ARX",
}

#: the paper's three methods and the baseline, in the order of its tables
PAPER_METHODS = ("ksindyc", "n3arx", "nl2sq")


def names() -> list[str]:
    """Registered method names, sorted."""
    return sorted(METHODS)


def get_class(name: str) -> type[Identifier]:
    """The identifier class registered as ``name`` (or ``"pkg.module:Class"``)."""
    target = METHODS.get(name, name if ":" in name else None)
    if target is None:
        raise KeyError(f"unknown method {name!r}; registered: {', '.join(names())}")
    mod, cls = target.split(":", 1)
    return getattr(importlib.import_module(mod), cls)


def get(name: str, **hyperparameters: Any) -> Identifier:
    """An unfitted identifier; hyperparameters as keywords (``plant=...`` where needed)."""
    return get_class(name)(**hyperparameters)
