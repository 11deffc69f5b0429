# @package _global_
# Data-size ablation: the first 5 % ... 100 % of the training record (PRBS), tested on a
# fresh realisation (holdout protocol, so the test set does not shrink with the data).
#   nlsysid-run -m experiment=data_size seed=0,1,2
defaults:
  - override /protocol: holdout
  - override /excitation: prbs
  - override /noise: none
  - override /canm: default

task_name: data_size${nlsysid.quick:"","_quick"}
tags: [ablation, data_size]

hydra:
  sweeper:
    params:
      plant: three_tank,cstr,heat_exchanger,bioreactor,distillation
      method: ksindyc,n3arx,nl2sq,sindyc
      protocol.train_fraction: 0.05,0.1,0.3,0.7,1.0
