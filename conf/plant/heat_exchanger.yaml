# Counter-current fluid-fluid heat exchanger with an LMTD (paper Eqs. 39-42, corrected).
# Every field of nlsysid.plants.HeatExchanger is listed, so `plant.<field>=value`
# overrides it; the values mirror the class defaults (tests/test_configs.py checks).
# quick=true shortens the horizon to a fifth.
_target_: nlsysid.plants.HeatExchanger
_convert_: all
# operating data and sampling (time unit: min)
x0: [115.0, 150.0]
u_init: [40.0]
u_nom: [40.0]
prbs_range: [36.0, 44.0]
u_bounds: [0.0, .inf]
dt: 0.1
horizon: ${nlsysid.quick:60.0,12.0}
prbs_period: 1.5
# physical parameters: unit, provenance, meaning
Tci: 40.0  # °F, chosen: coolant inlet temperature
Tpi: 150.0  # °F, chosen: process inlet temperature (= initial Tpo)
Cpc: 1.0  # Btu/(lbm °F), chosen: coolant heat capacity
Cpp: 1.0  # Btu/(lbm °F), chosen: process heat capacity
Fp: 2.66287  # lbm/min, derived: process flow (energy balance at the operating point)
UA: 8.88031  # Btu/(min °F), derived: overall conductance (Q / dTlm)
Mc: 100.0  # lbm, chosen: coolant holdup
Mp: 100.0  # lbm, chosen: process holdup
