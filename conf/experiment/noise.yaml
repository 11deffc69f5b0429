# @package _global_
# Noise ablation: white measurement noise at 40, 30, 20 and 10 dB SNR on the measured records
# (PRBS, holdout protocol); models are scored against the noise-free output. The
# noise-free reference is experiment=holdout.
#   nlsysid-run -m experiment=noise seed=0,1,2
defaults:
  - override /protocol: holdout
  - override /excitation: prbs
  - override /canm: default

task_name: noise${nlsysid.quick:"","_quick"}
tags: [ablation, noise]

hydra:
  sweeper:
    params:
      plant: three_tank,cstr,heat_exchanger,bioreactor,distillation
      method: arx,ksindyc,n3arx,nl2sq,sindyc
      noise: snr40,snr30,snr20,snr10
