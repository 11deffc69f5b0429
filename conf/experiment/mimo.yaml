# @package _global_
# The 2x2 plant (the column in its LV configuration: reflux and boil-up to xD and xB)
# under per-input PRBS, every method, the honest protocol; per-channel metrics and the
# pairwise Δ0 matrix are logged (issue 24).
#   nlsysid-run -m experiment=mimo seed=0,1,2
defaults:
  - override /plant: distillation_lv
  - override /protocol: holdout
  - override /excitation: prbs
  - override /noise: none
  - override /canm: default

task_name: mimo${nlsysid.quick:"","_quick"}
tags: [mimo]

hydra:
  sweeper:
    params:
      method: arx,ksindyc,n3arx,nl2sq,sindyc
