# nl2sq: Grey-box nonlinear least squares (Levenberg–Marquardt) on the simulation error.
# Hyperparameters of nlsysid.identify.nl2sq.NL2SQ (its docstring explains each, its
# _parameter_constraints say what each may be);
# `plant` is injected at run time (_partial_); values mirror the class defaults
# (tests/test_configs.py checks); ${nlsysid.quick:full,quick} shortens quick=true runs.
_target_: nlsysid.identify.nl2sq.NL2SQ
_partial_: true
_convert_: all
params: null
perturbation: 0.3
perturbation_kind: sign
random_state: null  # set per run from the seed (SeedSequence 'fit' stream)
n_starts: 1
initial_guess: null
bounds: null
method: null
estimate_x0: false
jacobian: sensitivity
diff_step: null
sensitivity_error_control: false
rtol: 1.0e-08
atol: 1.0e-10
ftol: 1.0e-08
xtol: 1.0e-08
gtol: 1.0e-08
max_nfev: ${nlsysid.quick:100,20}
initial_step: 0.3
rhs_difference: analytic
rel_step: null
mismatch_param: null  # model mismatch: a parameter NL2SQ keeps fixed, set wrong
mismatch_factor: 1.0  # ... at this factor times its true value
mechanism: null  # model mismatch: a simplified mechanism (nlsysid.mismatch.MECHANISMS)
max_rhs_evals_per_sample: 200  # deterministic stop of a crawling trial integration
max_seconds: null  # wall-clock safety valve, off: a fit it cut would depend on the load
