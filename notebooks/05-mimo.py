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
# # MIMO: the column with reflux and boil-up, two outputs
#
# The paper leaves multi-input, multi-output plants as future work. Here the same
# Bequette column as the paper's (Eqs. 47-52) runs in its LV configuration: reflux `L`
# and boil-up `V` in, distillate `xD` and bottoms `xB` out (`distillation_lv`; deviation
# `dc_lv_configuration`).
#
# * the excitation: a PRBS per input, each with its own range, clock and random stream;
# * the nonlinearity: Δ0 per input-output pair, one input stepped at a time (deviation
#   `canm_mimo`), with a class per pair and the maximum as the aggregate;
# * the models: every method on both outputs, scored per output (`metrics.evaluate`
#   gives `fit_percent/<output>` beside the declared aggregates).
#
# `NLSYSID_NOTEBOOK_QUICK=1` (set by the tests) shortens the records.

# %%
import os

import numpy as np
import pandas as pd
from IPython.display import display

import nlsysid
from nlsysid import canm, metrics, protocols, viz
from nlsysid.protocols import fresh_excitation
from nlsysid.signals import PRBS, Step
from nlsysid.simulate import simulate_excitation

# %matplotlib inline
QUICK = os.environ.get("NLSYSID_NOTEBOOK_QUICK") == "1"
plant = nlsysid.plants.get("distillation_lv")
print(plant.input_names, "->", plant.output_names)
print("PRBS range per input:", [plant.prbs_range_of(j) for j in range(plant.n_inputs)])

# %% [markdown]
# ## Δ0 per pair
# A step in `L` alone, then in `V` alone, the other input held at its initial level.

# %%
d0 = canm.delta0(plant, Step(), canm.CANMOptions(), rng=np.random.default_rng(0))
display(d0.to_frame()[["input", "output", "delta0", "level", "case"]])
print(f"aggregate (maximum over pairs): {d0.delta0:.3g} ({d0.level})")

# %% [markdown]
# ## Data: a PRBS on each input, trained on one draw, tested on a fresh one

# %%
horizon = 40.0 if QUICK else None
rng = np.random.default_rng(0)
train = simulate_excitation(plant, PRBS(), rng=rng, horizon=horizon)
g = np.random.default_rng(1)
test = simulate_excitation(
    plant, fresh_excitation(PRBS(), plant, g), rng=g, horizon=horizon
)
split = protocols.get("holdout").split(train, test, np.random.default_rng(2))
print(f"u has shape {train.u.shape}, y has shape {train.y.shape}")

# %% [markdown]
# ## Every method on both outputs
# SINDYc warns that its library columns are collinear: a binary PRBS makes `L^2` a
# combination of `L` and `1` (and the short quick record adds more); the warning says
# what to do about it.

# %%
names = (
    ["arx", "sindyc", "nl2sq"]
    if QUICK
    else ["arx", "ksindyc", "sindyc", "nl2sq", "n3arx"]
)
rows, sims = [], {}
for name in names:
    model = nlsysid.methods.get(name, plant=plant).fit(split.train, split.train_mask)
    sim = model.simulate(split.test)
    sims[name] = sim
    s = metrics.evaluate(
        split.test.y,
        sim.y,
        split.test_mask,
        n_warmup=model.n_warmup_,
        names=plant.output_names,
    )
    rows.append(
        {
            "method": name,
            **{f"fit % {o}": s[f"fit_percent/{o}"] for o in plant.output_names},
            "fit % (mean)": s["fit_percent"],
        }
    )
display(pd.DataFrame(rows).round(2))

# %% [markdown]
# ## The figure: one panel per output and per input

# %%
best = max(rows, key=lambda r: r["fit % (mean)"])["method"]
frame = viz.predictions_frame(
    split.test.t, split.test.u, split.test.y, sims[best].y, split.test_mask
)
fig = viz.true_vs_predicted(
    frame,
    title=f"distillation_lv, {best}: test record",
    time_unit=plant.time_unit,
    y_label=[f"{o} [{u}]" for o, u in zip(plant.output_names, plant.output_units)],
    u_label=[f"{i} [{u}]" for i, u in zip(plant.input_names, plant.input_units)],
)
display(fig)
