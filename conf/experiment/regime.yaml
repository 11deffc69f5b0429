# @package _global_
# Regime search for Table 4 (issue 23 item 3; nlsysid.replication.regimes): measurement
# noise under the paper protocol (random 70/30 of one record), the regime the other grids
# leave out (the noise ablation runs the holdout protocol). Step and PRBS, so that the
# regimes cover every printed cell, at two SNRs: 30 dB (the realistic protocol's, so the
# two protocols compare at one SNR) and 20 dB (the grid's sweep time is measured in
# bench/RESULTS.md, "Reruns of the pipeline"). Models are scored against the noise-free
# output, as in experiment=noise.
#   nlsysid-run -m experiment=regime seed=0
defaults:
  - override /protocol: paper
  - override /canm: default

task_name: regime${nlsysid.quick:"","_quick"}
tags: [ablation, regime]

hydra:
  sweeper:
    params:
      plant: three_tank,cstr,heat_exchanger,bioreactor,distillation
      excitation: step,prbs
      method: ksindyc,n3arx,nl2sq,sindyc
      noise: snr30,snr20
