# sindyc: Plain SINDYc with a polynomial library of degree ``degree`` (2 or 3).
# Hyperparameters of nlsysid.identify.sindyc.SINDYc (its docstring explains each);
# `plant` is injected at run time (_partial_); values mirror the class defaults
# (tests/test_configs.py checks); ${nlsysid.quick:full,quick} shortens quick=true runs.
_target_: nlsysid.identify.sindyc.SINDYc
_partial_: true
_convert_: all
degree: 2
threshold: null
n_coarse: ${nlsysid.quick:11,5}
n_fine: ${nlsysid.quick:8,2}
lambda_min: 0.0001
lambda_max: 10.0
differentiation: auto
fd_order: 6
weak_width: null
refine: auto
n_refine: 1
refine_pool: best
n_prune: 0
stability_starts: 0
refine_nfev: 20
n_ensemble: 0
support: sweep
random_state: 0
drop_endpoints: auto
scaling: true
max_iter: 20
alpha: auto
parsimony: 0.01
select_on: states
select_samples: 100000
rtol: 1.0e-08
bound_factor: 100.0
max_seconds: null
