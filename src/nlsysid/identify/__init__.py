"""Identification methods behind one estimator interface (see :mod:`nlsysid.methods`)."""

from nlsysid.identify.base import IdentificationError, Identifier, diverged_like

__all__ = ["IdentificationError", "Identifier", "diverged_like"]
