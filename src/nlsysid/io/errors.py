"""The errors of reading measured data: a file that is not a trajectory, data not here."""

from __future__ import annotations


class DataFormatError(ValueError):
    """A data file cannot be read as a trajectory (the message names file, line, column)."""


class DataUnavailableError(FileNotFoundError):
    """A data set is not on this machine (the message says where it was looked for)."""
