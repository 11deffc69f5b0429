"""The errors and warning of the plant contract (one module, so that
:mod:`nlsysid.plants.base` and :mod:`nlsysid.plants.inputs` share them)."""

from __future__ import annotations


class PlantConfigError(ValueError):
    """A plant parameter or operating datum is invalid (the message names the field)."""


class InputRangeError(ValueError):
    """An input lies outside the plant's admissible (physical) range."""


class InputRangeWarning(UserWarning):
    """An input lies outside the paper's operating range but is still physical."""
