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
# # CANM explained on one plant
#
# CANM measures how nonlinear a plant is by comparing two responses to the same input
# (paper Eq. 2):
#
# * $y_\mathrm{true}$: the plant itself;
# * $y_\mathrm{lin}$: its Jacobian linearisation at the operating point $P$.
#
# $$\Delta_0 = \frac{\left|\int_0^{t_f} y_\mathrm{true}\,dt - \int_0^{t_f} y_\mathrm{lin}\,dt\right|}{\left|\int_0^{t_f} y_\mathrm{true}\,dt\right|}$$
#
# over a window $[0, t_f]$: the settling time of the nonlinear response for a stable point
# (Table 1). Both responses are min-max normalised by $y_\mathrm{true}$ over the window
# (§4.2). $\Delta_0 \le 0.3$ is mild, $\le 0.7$ medium, above that high (Eq. 8). Here:
# the CSTR under its nominal step (coolant flow 100 → 102 l/min), with the default
# reading of every choice the paper leaves open (`nlsysid.canm.CANMOptions`).

# %%
import os

import numpy as np
from IPython.display import display
from matplotlib.figure import Figure

import nlsysid
from nlsysid import canm
from nlsysid.signals import Step

# %matplotlib inline
QUICK = os.environ.get("NLSYSID_NOTEBOOK_QUICK") == "1"
plant = nlsysid.plants.get("cstr")
options = canm.CANMOptions()  # point="final", normalisation="minmax", band=0.02, ...
result = canm.delta0(plant, Step(), options)
print(
    f"Δ0 = {result.delta0:.4f} ({result.level}); case {result.case}; t_f = {result.t_f:.3f} {plant.time_unit}"
)
print("linearisation point P:", result.x_op, "at u =", result.u_op)
print("eigenvalues at P:", np.round(result.eigenvalues, 4))

# %% [markdown]
# ## The two responses, the window and the area between them

# %%
t, y_true, y_lin = result.t, result.y_true, result.y_lin
in_window = t <= result.t_f
fig = Figure(figsize=(7.5, 4.2), layout="constrained")
ax = fig.subplots()
ax.plot(t, y_true, color="k", lw=1.5, label=r"$y_\mathrm{true}$ (nonlinear plant)")
ax.plot(
    t,
    y_lin,
    color="C1",
    ls="--",
    lw=1.5,
    label=r"$y_\mathrm{lin}$ (Jacobian linearisation at P)",
)
ax.fill_between(
    t[in_window],
    y_true[in_window],
    y_lin[in_window],
    color="C1",
    alpha=0.25,
    label="area between them (numerator of Eq. 2)",
)
ax.axvspan(
    t[0],
    result.t_f,
    color="0.9",
    zorder=-1,
    label=f"window $[0, t_f]$, $t_f$ = {result.t_f:.2f} {plant.time_unit}",
)
ax.set_xlabel(f"t [{plant.time_unit}]")
ax.set_ylabel(f"{plant.output_names[0]} [{plant.output_units[0]}]")
ax.set_title(
    f"CSTR, step: Δ0 = {result.delta0:.3f} ({result.level})", fontsize="medium"
)
ax.legend(fontsize="small", frameon=False)
display(fig)

# %% [markdown]
# ## Δ0 by hand
# Normalise both responses by the min-max of $y_\mathrm{true}$ over the window, integrate
# each over the window (trapezoids; the last partial interval interpolated) and take the
# ratio of Eq. 2. It is the value `canm.delta0` returned.

# %%
k = int(np.searchsorted(t, result.t_f, side="right"))
lo = min(y_true[:k].min(), np.interp(result.t_f, t, y_true))
hi = max(y_true[:k].max(), np.interp(result.t_f, t, y_true))
a_true = canm.integral_to(t, (y_true - lo) / (hi - lo), result.t_f)
a_lin = canm.integral_to(t, (y_lin - lo) / (hi - lo), result.t_f)
by_hand = abs(a_true - a_lin) / abs(a_true)
print(f"∫ y_true = {a_true:.5f}, ∫ y_lin = {a_lin:.5f}  ->  Δ0 = {by_hand:.6f}")
assert np.isclose(by_hand, result.delta0, rtol=1e-9)

# %% [markdown]
# ## The class depends on the operating region
# A larger step drives the plant further from P, and the linearisation is worse. (The
# PRBS variant of the paper uses the whole record as its window.)

# %%
for u_final in [102.0, 106.0] if QUICK else [101.0, 102.0, 104.0, 106.0, 108.0]:
    r = canm.delta0(plant, Step(u_final=u_final), options)
    print(f"step 100 -> {u_final:5.1f} l/min: Δ0 = {r.delta0:.3f} ({r.level})")
