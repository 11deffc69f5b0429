# No measurement noise.
_target_: nlsysid.noise.add_measurement_noise
_partial_: true
snr_db: null
