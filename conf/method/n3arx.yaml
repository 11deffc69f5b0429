# n3arx: Neural NARX with one hidden ReLU layer (paper §3.3, Eq. 27), seeded, CPU torch.
# Hyperparameters of nlsysid.identify.n3arx.N3ARX (its docstring explains each);
# `plant` is injected at run time (_partial_); values mirror the class defaults
# (tests/test_configs.py checks); ${nlsysid.quick:full,quick} shortens quick=true runs.
_target_: nlsysid.identify.n3arx.N3ARX
_partial_: true
_convert_: all
# lags per channel: a scalar for every channel, or a list, na one per output, nb and nk one
# per input (e.g. method.na=[2,1])
na: null
nb: null
nk: 1  # input delay in samples: u(t-nk), ... (a plant with dead time takes its delay)
width: null
lag_grid: ${nlsysid.quick:[1,2,3],[1]}
width_grid: ${nlsysid.quick:[8,16,32],[4]}
search: coordinate
val_fraction: 0.2
val_split: end
increment: true
linear_term: true
early_stopping: free_run
eval_every: 4
refit: null  # auto: true with adam, false with lm
solver: adam
epochs: ${nlsysid.quick:300,20}
batch_size: 128
learning_rate: 0.0003
weight_decay: 0.001
lr_decay: true
patience: ${nlsysid.quick:60,5}
max_iter: 100
lm_patience: 8
finetune_steps: 0
finetune_horizon: 100
finetune_batch: 16
finetune_lr: 0.0003
finetune_solver: adam  # lm: Levenberg-Marquardt on the whole free run's error
divergence_factor: 100.0
random_state: null  # set per run from the seed (SeedSequence 'fit' stream)
