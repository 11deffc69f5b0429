"""Declarative hyperparameter constraints, in the manner of scikit-learn's
``_parameter_constraints``.

An identifier declares, per ``__init__`` argument, a list of constraints; the value is valid
when it satisfies any of them. :func:`validate_params` checks every declared value without
data, so a bad setting fails with one line that names it before any work starts (a sweep
checks every job this way). Rules that tie two hyperparameters together stay in the
estimator's ``_check_hyperparameters``.

Examples
--------
>>> _parameter_constraints = {
...     "epochs": [Interval("int", 1, None)],
...     "solver": [Options("adam", "lm")],
...     "max_seconds": [None, Interval("real", 0, None, closed="neither")],
... }
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from numbers import Integral, Real
from typing import Any, Literal

import numpy as np

#: a constraint entry that accepts any value (a plant, a callable, an array)
NO_VALIDATION = "no_validation"


class ConstraintError(ValueError):
    """A hyperparameter is outside its declared constraints (the message names it)."""


def _is_int(v: Any, whole_floats: bool) -> bool:
    if isinstance(v, bool | np.bool_):
        return False
    if isinstance(v, Integral):
        return True
    return whole_floats and isinstance(v, float) and v.is_integer()


def _is_real(v: Any) -> bool:
    return (
        isinstance(v, Real)
        and not isinstance(v, bool | np.bool_)
        and math.isfinite(float(v))
    )


@dataclass(frozen=True)
class Interval:
    """A number in an interval.

    Parameters
    ----------
    kind : {"int", "real"}
        ``int``: an integer (``whole_floats`` also takes ``2.0``, as YAML may give it);
        ``real``: a finite real number (an integer too).
    low, high : float or None
        Bounds; ``None`` is unbounded on that side.
    closed : {"both", "left", "right", "neither"}
        Which bounds belong to the interval.
    whole_floats : bool
        Accept whole floats as integers.
    """

    kind: Literal["int", "real"]
    low: float | None
    high: float | None
    closed: Literal["both", "left", "right", "neither"] = "both"
    whole_floats: bool = False

    def is_satisfied_by(self, v: Any) -> bool:
        ok = _is_int(v, self.whole_floats) if self.kind == "int" else _is_real(v)
        if not ok:
            return False
        lo_in = self.closed in ("both", "left")
        hi_in = self.closed in ("both", "right")
        above = self.low is None or v > self.low or (lo_in and v == self.low)
        below = self.high is None or v < self.high or (hi_in and v == self.high)
        return above and below

    def __str__(self) -> str:
        what = "an integer" if self.kind == "int" else "a finite number"
        lo_in = self.closed in ("both", "left")
        hi_in = self.closed in ("both", "right")
        if self.low is not None and self.high is not None:
            return (
                f"{what} in {'[' if lo_in else '('}{self.low:g}, "
                f"{self.high:g}{']' if hi_in else ')'}"
            )
        if self.low is not None:
            return f"{what} {'>=' if lo_in else '>'} {self.low:g}"
        if self.high is not None:
            return f"{what} {'<=' if hi_in else '<'} {self.high:g}"
        return what


@dataclass(frozen=True, init=False)
class Options:
    """One of a fixed set of values (strings, booleans)."""

    values: tuple[Any, ...]

    def __init__(self, *values: Any) -> None:
        object.__setattr__(self, "values", tuple(values))

    def is_satisfied_by(self, v: Any) -> bool:
        # identity for booleans: 1 == True must not pass as True
        return any(
            (v is o) if isinstance(o, bool) else (type(v) is type(o) and v == o)
            for o in self.values
        )

    def __str__(self) -> str:
        return _join([repr(o) for o in self.values])


@dataclass(frozen=True)
class Boolean:
    """``True`` or ``False``."""

    def is_satisfied_by(self, v: Any) -> bool:
        return isinstance(v, bool | np.bool_)

    def __str__(self) -> str:
        return "true or false"


@dataclass(frozen=True)
class Sequence:
    """A non-empty list or tuple whose entries all satisfy ``item``."""

    item: Interval | Options | Boolean | InstanceOf
    allow_empty: bool = False

    def is_satisfied_by(self, v: Any) -> bool:
        if isinstance(v, str | bytes) or not isinstance(v, Iterable):
            return False
        items = list(v)
        return (self.allow_empty or bool(items)) and all(
            self.item.is_satisfied_by(i) for i in items
        )

    def __str__(self) -> str:
        kind = "list" if self.allow_empty else "non-empty list"
        return f"a {kind}, each {self.item}"


@dataclass(frozen=True)
class InstanceOf:
    """An instance of one of ``types``, described by ``what``."""

    types: tuple[type, ...]
    what: str

    def is_satisfied_by(self, v: Any) -> bool:
        return isinstance(v, self.types)

    def __str__(self) -> str:
        return self.what


Constraint = Interval | Options | Boolean | Sequence | InstanceOf

#: what ``random_state`` may be: None, a seed, or a numpy Generator
RANDOM_STATE = [
    None,
    Interval("int", 0, None),
    InstanceOf((np.random.Generator,), "a numpy Generator"),
]


def _join(parts: list[str]) -> str:
    return parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " or " + parts[-1]


def describe(constraints: list[Any]) -> str:
    """``"None or an integer >= 1"``: what a constraint list accepts, in words."""
    return _join(["None" if c is None else str(c) for c in constraints])


def satisfies(value: Any, constraints: list[Any] | str) -> bool:
    """Whether ``value`` satisfies any of ``constraints`` (``None`` in the list: None)."""
    if constraints == NO_VALIDATION:
        return True
    return any(
        (value is None) if c is None else c.is_satisfied_by(value) for c in constraints
    )


def validate_params(
    owner: str,
    params: Mapping[str, Any],
    constraints: Mapping[str, Any],
    error: type[Exception] = ConstraintError,
) -> None:
    """Check every declared value of ``params`` against ``constraints``.

    Parameters
    ----------
    owner : str
        Named first in the message (the method's registry name).
    params : mapping
        Hyperparameter values (``estimator.get_params(deep=False)``).
    constraints : mapping
        Per name, a list of constraints or :data:`NO_VALIDATION`.
    error : exception class
        Raised for the first invalid value.

    Raises
    ------
    error
        ``"n3arx: epochs must be an integer >= 1, got 0"`` for the first invalid value.
    """
    for key, allowed in constraints.items():
        if key not in params:
            continue
        v = params[key]
        if not satisfies(v, allowed):
            raise error(f"{owner}: {key} must be {describe(allowed)}, got {v!r}")
