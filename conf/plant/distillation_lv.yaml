# The column in its LV configuration as a 2x2 plant: reflux L and boil-up V in, xD and xB
# out (the Bequette column of distillation.yaml, V an input). Every field of
# nlsysid.plants.DistillationLV is listed, so `plant.<field>=value` overrides it; the values
# mirror the class defaults (tests/test_configs.py checks). Per-input fields take one value
# per input, [L, V]: plant.prbs_range=[[2.6,2.8],[3.1,3.3]]. quick=true shortens the horizon
# to a fifth.
_target_: nlsysid.plants.DistillationLV
_convert_: all
# operating data and sampling (time unit: min); chosen: the nominal point L = 2.704,
# V = 3.204 (D = B = 0.5) at rest, a step to both PRBS highs, PRBS +-0.125 around it
# (D and B >= 0.25 at every corner), the column's 2.5 min clock for each input
x0: [0.7775035339303912, 0.6996668348412481, 0.6221640392925475, 0.549292193410722, 0.48437503920141095, 0.42447995661704174, 0.35849100766646796, 0.28982605135082334, 0.2224964660696097]
u_init: [2.704, 3.204]
u_nom: [2.829, 3.329]
prbs_range: [[2.579, 2.829], [3.079, 3.329]]
u_bounds: [-.inf, .inf]
dt: 0.1
horizon: ${nlsysid.quick:100.0,20.0}
prbs_period: [2.5, 2.5]
# physical parameters: unit, provenance, meaning
alpha: 1.5  # -, sourced: relative volatility (Bequette default)
F: 1.0  # kmol/min, sourced: feed flow
zF: 0.5  # mol frac, sourced: feed composition
qF: 1.0  # -, sourced: feed quality (1 = saturated liquid)
MD: 5.0  # kmol, sourced: reflux-drum holdup
MB: 5.0  # kmol, sourced: reboiler holdup
MT: 0.5  # kmol, sourced: tray holdup
