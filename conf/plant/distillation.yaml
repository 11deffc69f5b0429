# Binary distillation column, LV configuration, 9 stages (paper Eqs. 47-52, corrected).
# Every field of nlsysid.plants.DistillationColumn is listed, so `plant.<field>=value`
# overrides it; the values mirror the class defaults (tests/test_configs.py checks).
# quick=true shortens the horizon to a fifth.
_target_: nlsysid.plants.DistillationColumn
_convert_: all
# operating data and sampling (time unit: min)
x0: [0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5]
u_init: [2.704]
u_nom: [2.704]
prbs_range: [2.435, 2.972]
u_bounds: [-.inf, .inf]
dt: 0.1
horizon: ${nlsysid.quick:100.0,20.0}
prbs_period: 2.5
# physical parameters: unit, provenance, meaning
alpha: 1.5  # -, sourced: relative volatility (Bequette default)
F: 1.0  # kmol/min, sourced: feed flow
zF: 0.5  # mol frac, sourced: feed composition
qF: 1.0  # -, sourced: feed quality (1 = saturated liquid)
V: 3.204  # kmol/min, derived: boil-up (so D = B = 0.5)
MD: 5.0  # kmol, sourced: reflux-drum holdup
MB: 5.0  # kmol, sourced: reboiler holdup
MT: 0.5  # kmol, sourced: tray holdup
