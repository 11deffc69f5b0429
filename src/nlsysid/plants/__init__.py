"""Plant registry: ``names()``, ``get(name, **overrides)``, and the plant classes.

A new plant is one module defining a ``Plant`` subclass with a ``name`` (it registers
itself on import) plus ``conf/plant/<name>.yaml``. Plants outside the package register as
soon as their module is imported; ``get("pkg.module:Class")`` imports one by path.
"""

from __future__ import annotations

import importlib
from typing import Any

from nlsysid.plants.base import (
    REGISTRY,
    InputRangeError,
    InputRangeWarning,
    KeyTerm,
    Plant,
    PlantConfigError,
    param,
)
from nlsysid.plants.bioreactor import Bioreactor
from nlsysid.plants.cascaded_tanks import CascadedTanks
from nlsysid.plants.cstr import CSTR
from nlsysid.plants.distillation import DistillationColumn
from nlsysid.plants.distillation_lv import DistillationLV
from nlsysid.plants.heat_exchanger import HeatExchanger
from nlsysid.plants.three_tank import ThreeTank

__all__ = [
    "CSTR",
    "REGISTRY",
    "Bioreactor",
    "CascadedTanks",
    "DistillationColumn",
    "DistillationLV",
    "HeatExchanger",
    "InputRangeError",
    "InputRangeWarning",
    "KeyTerm",
    "Plant",
    "PlantConfigError",
    "ThreeTank",
    "get",
    "names",
    "param",
]

#: the paper's five plants, in the order of its tables
PAPER_PLANTS = ("three_tank", "cstr", "heat_exchanger", "bioreactor", "distillation")


def names() -> list[str]:
    """Registered plant names, sorted."""
    return sorted(REGISTRY)


def get(name: str, **overrides: Any) -> Plant:
    """An instance of the plant ``name``; keyword overrides change fields (``hA=6.5e5``).

    ``name`` may also be ``"package.module:ClassName"`` for a plant defined elsewhere.
    """
    if ":" in name:
        mod, cls = name.split(":", 1)
        module = importlib.import_module(mod)
        klass = getattr(module, cls, None)
        if not (isinstance(klass, type) and issubclass(klass, Plant)):
            raise KeyError(
                f"plant {name!r}: module {mod!r} has no Plant subclass {cls!r} "
                f"(got {type(klass).__name__ if klass is not None else 'nothing'})"
            )
        return klass(**overrides)
    if name not in REGISTRY:
        raise KeyError(f"unknown plant {name!r}; registered: {', '.join(names())}")
    return REGISTRY[name](**overrides)
