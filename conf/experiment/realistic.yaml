# @package _global_
# The paper's grid under the realistic protocol: the holdout split of records measured
# with white noise at 30 dB SNR (protocol.snr_db), scored against the noise-free output.
#   nlsysid-run -m experiment=realistic seed=0,1,2
#   nlsysid-run -m experiment=realistic seed=0,1,2 protocol.snr_db=20
defaults:
  - override /protocol: realistic
  - override /noise: none
  - override /canm: default

task_name: realistic${nlsysid.quick:"","_quick"}
tags: [realistic]

hydra:
  sweeper:
    params:
      plant: three_tank,cstr,heat_exchanger,bioreactor,distillation
      excitation: step,prbs
      method: ksindyc,n3arx,nl2sq,sindyc
