# White measurement noise on the measured channels at 10 dB SNR (models are scored
# against the noise-free output).
_target_: nlsysid.noise.add_measurement_noise
_partial_: true
snr_db: 10.0
