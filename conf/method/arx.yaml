# arx: Linear ARX model with the regressors of N3ARX, fitted by least squares.
# Hyperparameters of nlsysid.identify.arx.ARX (its docstring explains each);
# `plant` is injected at run time (_partial_); values mirror the class defaults
# (tests/test_configs.py checks); ${nlsysid.quick:full,quick} shortens quick=true runs.
_target_: nlsysid.identify.arx.ARX
_partial_: true
_convert_: all
# orders as MATLAB's arx takes [na nb nk]: a scalar for every pair, or per pair a list of
# lists, na n_y x n_y, nb and nk n_y x n_u (e.g. method.na=[[2,1],[0,1]])
na: null
nb: null
nk: 1  # input delay in samples: u(t-nk), ... (a plant with dead time takes its delay)
lag_grid: [1, 2, 3]
val_fraction: 0.2
val_split: end
random_state: null  # set per run from the seed (SeedSequence 'fit' stream)
divergence_factor: 100.0
