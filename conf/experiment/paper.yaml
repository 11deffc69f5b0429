# @package _global_
# The paper's grid (Table 4): five plants × {step, PRBS} × {kSINDYc, N3ARX, NL2SQ} plus
# the plain SINDYc baseline, under the paper protocol (random 70/30 of one record).
#   nlsysid-run -m experiment=paper seed=0,1,2
# A single cell without -m: nlsysid-run experiment=paper plant=cstr method=nl2sq
defaults:
  - override /protocol: paper
  - override /noise: none
  - override /canm: default

task_name: paper${nlsysid.quick:"","_quick"}
tags: [paper, table4]

hydra:
  sweeper:
    params:
      plant: three_tank,cstr,heat_exchanger,bioreactor,distillation
      excitation: step,prbs
      method: ksindyc,n3arx,nl2sq,sindyc
