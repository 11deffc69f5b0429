# Cascaded Tanks benchmark plant: the grey-box structure of Schoukens et al. (2016).
# Every field of nlsysid.plants.CascadedTanks is listed, so `plant.<field>=value`
# overrides it; the values mirror the class defaults (tests/test_configs.py checks).
# quick=true shortens the horizon to a fifth.
_target_: nlsysid.plants.CascadedTanks
_convert_: all
# operating data and sampling (time unit: s)
x0: [5.0, 5.0]
u_init: [2.8]
u_nom: [3.3]
prbs_range: [1.8, 3.8]
u_bounds: [0.0, 10.0]
dt: 4.0
horizon: ${nlsysid.quick:4092.0,818.4000000000001}
prbs_period: 200.0
# physical parameters: unit, provenance, meaning
k1: 0.05  # V^0.5/s, chosen: upper-tank outflow coefficient (initial guess)
k2: 0.05  # V^0.5/s, chosen: upper-to-lower inflow coefficient (normalisation of x1; held)
k3: 0.05  # V^0.5/s, chosen: lower-tank outflow coefficient (initial guess)
k4: 0.035  # 1/s, chosen: pump gain (initial guess)
k5: 0.5  # -, chosen: share of the upper overflow reaching the lower tank (initial guess)
x1_max: 10.0  # V, chosen: upper-tank overflow level (initial guess)
x2_max: 10.5  # V, chosen: lower-tank overflow level (initial guess, just above the sensor clip)
h0: 0.0  # V, chosen: lower-tank sensor zero offset (initial guess)
u0: 0.0  # V, chosen: pump offset (initial guess)
y_max: 10.0  # V, sourced: sensor clip (technical note: 10 V)
overflow_rate: 1.0  # 1/s, chosen: weir drain rate above an overflow level (smooth clip; held)
overflow_width: 0.02  # V, chosen: weir smoothing width (held)
a1: 0.5  # -, sourced: upper outlet-law exponent (Torricelli: 0.5)
a3: 0.5  # -, sourced: lower outlet-law exponent (Torricelli: 0.5)
# other settings
overflow: true
