# The honest protocol: train on one realisation, test on a fresh one (another PRBS draw,
# another step size). train_fraction < 1 uses the first part of the training record.
_target_: nlsysid.protocols.Holdout
train_fraction: 1.0
