# First 70 % of the record trains, the last 30 % tests.
_target_: nlsysid.protocols.Chronological
train_fraction: 0.7
