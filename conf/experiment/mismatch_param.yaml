# @package _global_
# Model mismatch for the grey box (Remark 2), a wrong parameter: NL2SQ fits the plant with
# the parameter nlsysid.mismatch.WRONG_PARAMS declares per plant (one it does not
# estimate) fixed 20 % low and 20 % high; PRBS, holdout, noise-free. The exact model's
# runs are the holdout grid's. Mismatched fits run under a tighter evaluation budget (a
# wrong model drives some trial parameter sets stiff, and the search wanders).
#   nlsysid-run -m experiment=mismatch_param seed=0,1,2
defaults:
  - override /protocol: holdout
  - override /excitation: prbs
  - override /method: nl2sq
  - override /noise: none
  - override /canm: default

task_name: mismatch${nlsysid.quick:"","_quick"}
tags: [ablation, mismatch]

method:
  mismatch_param: declared
  max_rhs_evals_per_sample: 10
  max_nfev: ${nlsysid.quick:30,20}

hydra:
  sweeper:
    params:
      plant: three_tank,cstr,heat_exchanger,bioreactor,distillation
      method.mismatch_factor: 0.8,1.2
