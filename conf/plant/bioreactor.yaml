# Continuous bioreactor (chemostat) with Haldane kinetics (paper Eqs. 43-46).
# Every field of nlsysid.plants.Bioreactor is listed, so `plant.<field>=value`
# overrides it; the values mirror the class defaults (tests/test_configs.py checks).
# quick=true shortens the horizon to a fifth.
_target_: nlsysid.plants.Bioreactor
_convert_: all
# operating data and sampling (time unit: h)
x0: [1.5302, 0.1746]
u_init: [0.3]
u_nom: [0.27]
prbs_range: [0.1, 0.3]
u_bounds: [0.0, 0.6]
dt: 0.02
horizon: ${nlsysid.quick:30.0,6.0}
prbs_period: 1.0
# physical parameters: unit, provenance, meaning
mu_max: 0.53  # 1/h, recalled: maximum specific growth rate
Km: 0.12  # g/l, recalled: saturation constant
K1: 0.4545  # l/g, recalled: substrate inhibition constant
Yxs: 0.4  # g/g, recalled: biomass yield
Sin: 4.0  # g/l, recalled: feed substrate concentration
