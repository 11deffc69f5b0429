# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Identify your own plant from a CSV file
#
# End to end: a plant of your own (one small `Plant` subclass), measurements in a CSV
# file, loaded with `nlsysid.io.read_csv`, identified by NL2SQ (grey box: the structure
# is yours, the parameter is estimated) and kSINDYc (your key term), and checked on a
# second record. Here the "measurements" are simulated and written to a temporary
# folder, so the notebook runs anywhere; with real data you start at step 2.

# %%
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
from IPython.display import display
from matplotlib.figure import Figure

import nlsysid
from nlsysid import io, metrics
from nlsysid.noise import add_measurement_noise
from nlsysid.plants import KeyTerm, Plant, param
from nlsysid.signals import PRBS
from nlsysid.simulate import simulate_excitation

# %matplotlib inline
QUICK = os.environ.get("NLSYSID_NOTEBOOK_QUICK") == "1"


# %% [markdown]
# ## 1. Your plant: a tank with a Torricelli outflow
# $\dot h = q/A - c\sqrt{h}$, $y = h$. Key terms are module-level functions of
# time-first arrays `(x, u, plant)`; parameters carry a unit, a provenance and bounds.


# %%
def sqrt_level(x, u, plant):
    """Key term sqrt(h) (the outflow)."""
    return np.sqrt(np.maximum(x[:, 0], 0.0))


@dataclass(frozen=True, kw_only=True)
class Tank(Plant):
    """One tank fed by a pump, draining through an orifice."""

    name: ClassVar[str] = "notebook_tank"
    state_names: ClassVar[tuple[str, ...]] = ("h",)
    state_units: ClassVar[tuple[str, ...]] = ("m",)
    input_names: ClassVar[tuple[str, ...]] = ("q",)
    input_units: ClassVar[tuple[str, ...]] = ("m^3/s",)
    output_states: ClassVar[tuple[int, ...]] = (0,)
    time_unit: ClassVar[str] = "s"
    key_terms: ClassVar[tuple[KeyTerm, ...]] = (KeyTerm("sqrt(h)", sqrt_level),)
    library_terms: ClassVar[tuple[str, ...]] = ("1", "u", "k")
    greybox_params: ClassVar[tuple[str, ...]] = ("c",)

    A: float = param(
        0.5, unit="m^2", provenance="chosen", bounds=(0, math.inf), doc="cross-section"
    )
    c: float = param(
        0.02,
        unit="m^0.5/s",
        provenance="chosen",
        bounds=(0, math.inf),
        doc="outflow coefficient",
    )

    x0: tuple[float, ...] = (0.5,)
    u_init: tuple[float, ...] = (0.005,)
    u_nom: tuple[float, ...] = (0.006,)
    prbs_range: tuple[float, float] = (0.004, 0.008)
    u_bounds: tuple[float, float] = (0.0, 1.0)
    dt: float = 2.0
    horizon: float = 1200.0
    prbs_period: float = 60.0

    def rhs(self, t, x, u):
        return np.array([u[0] / self.A - self.c * math.sqrt(max(x[0], 0.0))])

    def jacobian(self, x, u):
        h = max(float(x[0]), 1e-9)
        return np.array([[-0.5 * self.c / math.sqrt(h)]]), np.array([[1.0 / self.A]])


true_plant = Tank(c=0.025)  # the "real" tank; our model starts from c = 0.02
horizon = 600.0 if QUICK else 1200.0

# %% [markdown]
# ## 2. Measurements as CSV files (an estimation and a validation record, 40 dB noise)

# %%
folder = Path(tempfile.mkdtemp(prefix="nlsysid_csv_"))
names = {"u": ["pump_flow"], "x": ["level"], "y": ["level_sensor"]}
paths = {}
for record, seed in (("estimation", 1), ("validation", 2)):
    rng = np.random.default_rng(seed)
    traj = simulate_excitation(true_plant, PRBS(), rng=rng, horizon=horizon)
    traj = add_measurement_noise(traj, 40.0, rng)  # a 40 dB sensor
    paths[record] = io.write_csv(
        traj, folder / f"{record}.csv", names=names, time="time_s"
    )
print(paths["estimation"].read_text().splitlines()[:3])

# %% [markdown]
# ## 3. Load them: name the time, input, output and state columns
# (Without a time column give `dt=` instead; a file with a missing column, a ragged row, a
# NaN or a repeated time stamp raises `DataFormatError` naming the line and column.)

# %%
load = {
    "time": "time_s",
    "inputs": "pump_flow",
    "outputs": "level_sensor",
    "states": "level",
    "require_uniform": True,
}
est = io.read_csv(paths["estimation"], **load)
val = io.read_csv(paths["validation"], **load)
print(est.n_samples, "samples, dt =", est.dt, "s; states:", est.meta["state_names"])

try:
    bad = folder / "bad.csv"
    bad.write_text("time_s,pump_flow,level_sensor\n0,0.005,0.5\n2,0.005\n")
    io.read_csv(bad, time="time_s", inputs="pump_flow", outputs="level_sensor")
except io.DataFormatError as err:
    print("DataFormatError:", err)

# %% [markdown]
# ## 4. Identify: NL2SQ (grey box) and kSINDYc (your key term)

# %%
model_plant = Tank()  # the structure, with our initial guess c = 0.02
nl2sq = nlsysid.methods.get("nl2sq", plant=model_plant, perturbation=0.0).fit(est)
print("NL2SQ:", {k: round(v, 5) for k, v in nl2sq.params_.items()}, "(true c = 0.025)")
# noisy levels: smoothed derivatives (Savitzky-Golay per input segment)
ksindyc = nlsysid.methods.get(
    "ksindyc", plant=model_plant, differentiation="smoothed_fd"
).fit(est)
print("kSINDYc:", ksindyc.equations(4))

# %% [markdown]
# ## 5. Check both on the validation record (free run from its first state)

# %%
fig = Figure(figsize=(7.5, 4.0), layout="constrained")
ax = fig.subplots()
ax.plot(val.t, val.y[:, 0], color="k", lw=1.5, label="measured (validation.csv)")
for model, style in ((nl2sq, "-"), (ksindyc, "--")):
    sim = model.simulate(val)
    score = metrics.evaluate(val.y, sim.y, n_warmup=model.n_warmup_)
    ax.plot(
        val.t, sim.y[:, 0], ls=style, label=f"{model.name}: RMSE {score['rmse']:.2g} m"
    )
    print(
        model.name,
        {k: round(v, 6) for k, v in score.items() if k in ("rmse", "fit_percent")},
    )
ax.set_xlabel("t [s]")
ax.set_ylabel("level h [m]")
ax.legend(frameon=False)
display(fig)
