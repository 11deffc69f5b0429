# The holdout split of records measured with white noise at snr_db (training and test
# record; models are scored against the noise-free output). The protocol carries its SNR:
# leave the noise group at none (another SNR there is a config error).
_target_: nlsysid.protocols.Realistic
train_fraction: 1.0
snr_db: 30.0
