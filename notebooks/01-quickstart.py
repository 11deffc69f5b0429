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
# # Quickstart: one plant, one method, one figure
#
# The exothermic CSTR of the paper (Eqs. 36-38) is excited by a PRBS on the coolant flow,
# the record is split by the paper's protocol (a random 70 % of the samples train, the
# other 30 % test), kSINDYc (SINDy with control on the plant's key-term library,
# Algorithm 1) is fitted on the training samples, and its **free-run simulation** is
# scored at the test samples.
#
# `NLSYSID_NOTEBOOK_QUICK=1` (set by the tests) shortens the record.

# %%
import os

import numpy as np
from IPython.display import display

import nlsysid
from nlsysid import metrics, protocols, viz
from nlsysid.signals import PRBS
from nlsysid.simulate import simulate_excitation

# %matplotlib inline
QUICK = os.environ.get("NLSYSID_NOTEBOOK_QUICK") == "1"
print("plants:", nlsysid.plants.names())
print("methods:", nlsysid.methods.names())

# %% [markdown]
# ## Data: the plant under a PRBS
# The plant's operating data (initial state, PRBS range and clock period, sample time) are
# its defaults; `rng` is the only source of randomness.

# %%
plant = nlsysid.plants.get("cstr")
rng = np.random.default_rng(0)
data = simulate_excitation(plant, PRBS(), rng=rng, horizon=3.0 if QUICK else None)
split = protocols.get("paper").split(data, None, rng)
print(
    f"{data.n_samples} samples over {data.t[-1]:g} {plant.time_unit}; "
    f"{split.train_mask.sum()} train, {split.test_mask.sum()} test"
)

# %% [markdown]
# ## Identify and simulate

# %%
model = nlsysid.methods.get("ksindyc", plant=plant).fit(split.train, split.train_mask)
print("\n".join(model.equations(4)))
sim = model.simulate(split.test)
scores = metrics.evaluate(
    split.test.y, sim.y, split.test_mask, n_warmup=model.n_warmup_
)
print({k: round(v, 6) if isinstance(v, float) else v for k, v in scores.items()})

# %% [markdown]
# ## The figure: true vs free-run output, test samples marked

# %%
frame = viz.predictions_frame(data.t, data.u, data.y, sim.y, split.test_mask)
fig = viz.true_vs_predicted(
    frame,
    title=f"CSTR, kSINDYc, RMSE {scores['rmse']:.2g} K",
    time_unit=plant.time_unit,
    y_label=f"{plant.output_names[0]} [{plant.output_units[0]}]",
    u_label=f"{plant.input_names[0]} [{plant.input_units[0]}]",
)
display(fig)
