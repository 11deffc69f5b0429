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
# # The Cascaded Tanks benchmark (measured data)
#
# Schoukens, Mattsson, Wigren and Noël's benchmark: a pump fills an upper tank that drains
# into a lower one; only the lower level is measured (Ts = 4 s), the upper tank overflows
# and the sensor clips at 10 V. Every method is trained on the estimation record and
# simulated **freely** on the test record from the initial state estimated on the
# estimation record; the score is the test RMSE in volts over all 1024 samples. A second
# score follows the `nonlinear-benchmarks` convention: the state is fitted to the first
# 50 test samples only and the free run is scored from sample 50 on. See
# `nlsysid.studies.cascaded_tanks` for how each method meets measured data (the grey
# box's estimated initial state, kSINDYc's estimated upper-tank level, the hybrid grey
# box's learned correction, kSINDYc from the output alone, the sensor clip).
#
# The data come through the `nonlinear-benchmarks` loader, pointed at an offline copy of
# `../shared/data` (or `$NLSYSID_SHARED_DATA`). Without it this notebook says so and
# skips the study. `NLSYSID_NOTEBOOK_QUICK=1` runs small settings and three methods; the
# full study is `python -m nlsysid.cli.cascaded_tanks`.

# %%
import os

from IPython.display import Markdown, display

from nlsysid import io
from nlsysid.studies import cascaded_tanks as study

# %matplotlib inline
QUICK = os.environ.get("NLSYSID_NOTEBOOK_QUICK") == "1"
try:
    data = io.load_cascaded_tanks()
except io.DataUnavailableError as err:
    data = None
    print(f"SKIPPED: the Cascaded Tanks data are not on this machine ({err})")
else:
    print(
        data.train.n_samples,
        "estimation +",
        data.test.n_samples,
        "test samples, Ts =",
        data.sampling_time,
        "s",
    )

# %% [markdown]
# ## Run the methods

# %%
if data is not None:
    settings = (
        study.StudySettings.quick(methods=("nl2sq", "ksindyc", "arx22"))
        if QUICK
        else study.StudySettings()
    )
    result = study.run_study(data, settings, log=print)

# %% [markdown]
# ## Our test RMSE beside the published numbers

# %%
if data is not None:
    display(Markdown(study.results_markdown(result)))

# %% [markdown]
# ## The fitted grey box and its Δ0

# %%
if data is not None:
    gb = result.greybox
    print("parameters:", {k: round(v, 4) for k, v in gb.params_.items()})
    print("estimated initial state x(0):", gb.x0_.round(3))
    d = result.delta0
    print(
        f"Δ0 (step) = {d['step']['delta0']:.3f} ({d['step']['class']}); "
        f"PRBS {d['prbs']['delta0']:.3f}; benchmark input {d['recorded']['delta0']:.3f}"
    )

# %% [markdown]
# ## Measured vs simulated test output

# %%
if data is not None:
    fig = study.plot_test_record(result)
    display(fig)
