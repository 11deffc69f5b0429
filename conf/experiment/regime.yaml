# @package _global_
# Regime search for Table 4 (issue 23 item 3): measurement noise under the paper protocol
# (random 70/30 of one record), the regime the other grids leave out (the noise ablation
# runs the holdout protocol). PRBS only: step and PRBS at four SNRs would double the
# sweep's cost past its budget; the step cells are covered noise-free by experiment=paper.
# Models are scored against the noise-free output, as in experiment=noise.
#   nlsysid-run -m experiment=regime seed=0
defaults:
  - override /protocol: paper
  - override /excitation: prbs
  - override /canm: default

task_name: regime${nlsysid.quick:"","_quick"}
tags: [ablation, regime]

hydra:
  sweeper:
    params:
      plant: three_tank,cstr,heat_exchanger,bioreactor,distillation
      method: ksindyc,n3arx,nl2sq,sindyc
      noise: snr40,snr30,snr20,snr10
