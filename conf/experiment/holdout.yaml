# @package _global_
# The paper's grid under the honest protocol: train on one realisation, test on a fresh
# one (another PRBS draw; for a step, another step size inside the PRBS range).
#   nlsysid-run -m experiment=holdout seed=0,1,2
defaults:
  - override /protocol: holdout
  - override /noise: none
  - override /canm: default

task_name: holdout${nlsysid.quick:"","_quick"}
tags: [holdout]

hydra:
  sweeper:
    params:
      plant: three_tank,cstr,heat_exchanger,bioreactor,distillation
      excitation: step,prbs
      method: ksindyc,n3arx,nl2sq,sindyc
