# @package _global_
# Model mismatch for the grey box (Remark 2), a simplified mechanism: NL2SQ fits the
# plant with the mechanism nlsysid.mismatch.MECHANISMS declares first for it (the CSTR's
# linearised Arrhenius term, the column's linear equilibrium line, the three-tank's
# linearised outflow, the heat exchanger's arithmetic mean temperature difference, the
# bioreactor's Monod kinetics); PRBS, holdout, noise-free, the budget of
# experiment=mismatch_param.
#   nlsysid-run -m experiment=mismatch_mechanism seed=0,1,2
defaults:
  - override /protocol: holdout
  - override /excitation: prbs
  - override /method: nl2sq
  - override /noise: none
  - override /canm: default

task_name: mismatch${nlsysid.quick:"","_quick"}
tags: [ablation, mismatch]

method:
  mechanism: declared
  max_rhs_evals_per_sample: 10
  max_nfev: ${nlsysid.quick:30,20}

hydra:
  sweeper:
    params:
      plant: three_tank,cstr,heat_exchanger,bioreactor,distillation
