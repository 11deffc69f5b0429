"""nlsysid: nonlinear system identification in coherence with a nonlinearity measure.

Implements CANM (the nonlinearity measure Δ0), kSINDYc, SINDYc, NL2SQ and N3ARX on five
process plants, with Hydra sweeps, MLflow tracking and the paper's replication.
"""

from importlib.metadata import PackageNotFoundError, version

from nlsysid import plants
from nlsysid.data import Trajectory
from nlsysid.linear import LinearModel, linear_response, linearize
from nlsysid.signals import PRBS, Excitation, Step
from nlsysid.simulate import SimulationError, simulate

try:
    __version__ = version("nlsysid")
except PackageNotFoundError:  # pragma: no cover - not installed
    __version__ = "0+unknown"


def __getattr__(name: str):  # lazy: methods import pysindy and torch
    if name == "methods":
        import importlib

        return importlib.import_module("nlsysid.methods")
    raise AttributeError(name)


__all__ = [
    "PRBS",
    "Excitation",
    "LinearModel",
    "SimulationError",
    "Step",
    "Trajectory",
    "linear_response",
    "linearize",
    "plants",
    "simulate",
]
