# arx: Linear ARX model with the regressors of N3ARX, fitted by least squares.
# Hyperparameters of nlsysid.identify.arx.ARX (its docstring explains each);
# `plant` is injected at run time (_partial_); values mirror the class defaults
# (tests/test_configs.py checks); ${nlsysid.quick:full,quick} shortens quick=true runs.
_target_: nlsysid.identify.arx.ARX
_partial_: true
_convert_: all
na: null
nb: null
nk: 1  # input delay in samples: u(t-nk), ... (a plant with dead time takes its delay)
lag_grid: [1, 2, 3]
val_fraction: 0.2
val_split: end
random_state: null  # set per run from the seed (SeedSequence 'fit' stream)
divergence_factor: 100.0
