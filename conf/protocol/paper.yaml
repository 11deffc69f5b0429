# The paper's protocol (Eqs. 29-31): a random 70 % of the samples of one record train,
# the other 30 % test (the free run covers the whole record).
_target_: nlsysid.protocols.PaperSplit
train_fraction: 0.7
