"""A plant's per-input operating data: one value shared by every input, or one per input.

``prbs_range`` and ``u_bounds`` are one pair ``(low, high)`` shared by every input (every
SISO plant) or a tuple of pairs, one per input; ``prbs_period`` is one period or one per
input. This module checks those fields (the messages name the field and the input:
``prbs_range[1] (V)``) and an input record column by column
(:meth:`nlsysid.plants.base.Plant.check_input`).
"""

from __future__ import annotations

import math
import warnings
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nlsysid.plants.errors import InputRangeError, InputRangeWarning, PlantConfigError


class Plant(Protocol):
    """What this module reads of a plant (:class:`nlsysid.plants.base.Plant` has it;
    structural, as base imports this module)."""

    name: str
    input_names: tuple[str, ...]
    input_units: tuple[str, ...]
    u_init: tuple[float, ...]
    u_nom: tuple[float, ...]
    prbs_period: float | tuple[float, ...]

    @property
    def n_inputs(self) -> int: ...
    def prbs_range_of(self, j: int) -> tuple[float, float]: ...
    def input_bounds_of(self, j: int) -> tuple[float, float]: ...


def is_number(v: Any) -> bool:
    """A real number (not a bool)."""
    return isinstance(v, int | float | np.floating | np.integer) and not isinstance(
        v, bool
    )


def is_pair(v: Any) -> bool:
    """``(low, high)``: a tuple of two numbers."""
    return isinstance(v, tuple) and len(v) == 2 and all(map(is_number, v))


def tuples(value: Any) -> Any:
    """Nested lists and tuples as tuples of floats (Hydra's ``[[0, 1], [2, 3]]``)."""
    if isinstance(value, list | tuple):
        return tuple(tuples(v) for v in value)
    return float(value)


def label(plant: Plant, j: int) -> str:
    """``[j] (name)``: input ``j`` in a field's message (``prbs_range[1] (V)``)."""
    return f"[{j}] ({plant.input_names[j]})"


def index(plant: Plant, j: Any) -> int:
    """``j`` checked as an index of one of the plant's inputs."""
    if isinstance(j, bool) or not isinstance(j, int | np.integer):
        raise TypeError(f"{plant.name}: input index must be an int, got {j!r}")
    if not 0 <= j < plant.n_inputs:
        raise IndexError(
            f"{plant.name}: input index {j} out of range: the plant has "
            f"{plant.n_inputs} input(s) ({', '.join(plant.input_names)})"
        )
    return int(j)


def pairs(plant: Plant, field: str) -> Any:
    """The field ``field`` (``prbs_range`` or ``u_bounds``) checked: one ordered pair, or
    one per input; a one-input plant's single pair in a tuple comes back as the pair."""
    value, n_u = getattr(plant, field), plant.n_inputs
    shape = (
        f"one pair (low, high) shared by every input or {n_u} pairs, one per input "
        f"({', '.join(plant.input_names)})"
    )
    if is_pair(value):
        items, labels = [value], [""]
    elif (
        isinstance(value, tuple) and value and all(isinstance(v, tuple) for v in value)
    ):
        if len(value) != n_u:
            raise PlantConfigError(
                f"{plant.name}: {field} must be {shape}, got {len(value)} pair(s)"
            )
        items, labels = list(value), [label(plant, j) for j in range(n_u)]
    else:
        raise PlantConfigError(f"{plant.name}: {field} must be {shape}, got {value!r}")
    for pair, where in zip(items, labels, strict=True):
        if not is_pair(pair):
            raise PlantConfigError(
                f"{plant.name}: {field}{where} must be a pair (low, high), got {pair!r}"
            )
        lo, hi = pair
        if not lo < hi:
            raise PlantConfigError(
                f"{plant.name}: {field}{where} low ({lo}) must be below high ({hi})"
            )
    return items[0] if len(items) == 1 else tuple(items)


def periods(plant: Plant) -> float | tuple[float, ...]:
    """``prbs_period`` checked: one positive period, or one per input."""
    value, n_u = plant.prbs_period, plant.n_inputs
    if isinstance(value, tuple):
        if len(value) != n_u:
            raise PlantConfigError(
                f"{plant.name}: prbs_period must be one period or {n_u} periods, one "
                f"per input ({', '.join(plant.input_names)}), got {value!r}"
            )
        items, labels = value, [label(plant, j) for j in range(n_u)]
    else:
        items, labels = (value,), [""]
    for v, where in zip(items, labels, strict=True):
        if not is_number(v) or not math.isfinite(v) or v <= 0:
            raise PlantConfigError(
                f"{plant.name}: prbs_period{where} must be positive, got {v}"
            )
    return items[0] if len(items) == 1 else tuple(items)


def columns(plant: Plant, u: ArrayLike) -> NDArray:
    """``u`` as ``(N, n_u)``: a 1-D array is ``N`` samples of a one-input plant, or one
    sample of every input (length ``n_u``) of a multi-input plant."""
    u = np.asarray(u, dtype=float)
    n_u = plant.n_inputs
    if u.ndim == 0:
        u = u.reshape(1, 1)
    elif u.ndim == 1:
        u = u[:, None] if n_u == 1 else u[None, :]
    if u.ndim != 2 or u.shape[1] != n_u:
        raise ValueError(
            f"{plant.name}: u has shape {u.shape}, expected (N, {n_u}): one column per "
            f"input ({', '.join(plant.input_names)})"
        )
    return u


def check_columns(plant: Plant, u: NDArray, where: str, stacklevel: int) -> None:
    """The body of :meth:`~nlsysid.plants.base.Plant.check_input` on ``u (N, n_u)``."""
    finite = np.all(np.isfinite(u), axis=0)
    if not np.all(finite):
        who = "" if plant.n_inputs == 1 else f" {plant.input_names[np.argmin(finite)]}"
        raise InputRangeError(f"{plant.name}: {where}{who} contains NaN or inf")
    if not u.size:
        return
    for j in range(plant.n_inputs):
        col, name, unit = u[:, j], plant.input_names[j], plant.input_units[j]
        lo, hi = plant.input_bounds_of(j)
        if col.min() < lo or col.max() > hi:
            raise InputRangeError(
                f"{plant.name}: {where} {name} in [{col.min():g}, {col.max():g}] "
                f"leaves the admissible range [{lo:g}, {hi:g}] {unit}"
            )
    for j in range(plant.n_inputs):
        col, name, unit = u[:, j], plant.input_names[j], plant.input_units[j]
        op = [*plant.prbs_range_of(j), plant.u_init[j], plant.u_nom[j]]
        olo, ohi = min(op), max(op)
        span = ohi - olo
        if col.min() < olo - 1e-9 * span or col.max() > ohi + 1e-9 * span:
            warnings.warn(
                f"{plant.name}: {where} {name} in [{col.min():g}, {col.max():g}] "
                f"leaves the paper's operating range [{olo:g}, {ohi:g}] {unit}",
                InputRangeWarning,
                stacklevel=stacklevel + 1,
            )
