# PRBS between low and high, held for clock_period (the paper's "u_prbs" columns). null
# takes the plant's prbs_range / prbs_period (Table 6), input by input. low, high and
# clock_period take one value shared by every input or a list, one per input
# (excitation.low=[2.6,3.1]); each input draws from its own stream (nlsysid.signals).
_target_: nlsysid.signals.PRBS
low: null
high: null
clock_period: null
kind: random      # random | mls
mls_bits: 7
start: random     # random | low | high | nominal
