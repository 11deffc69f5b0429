# Three-tank hydraulic process (paper Eqs. 32-35).
# Every field of nlsysid.plants.ThreeTank is listed, so `plant.<field>=value`
# overrides it; the values mirror the class defaults (tests/test_configs.py checks).
# quick=true shortens the horizon to a fifth.
_target_: nlsysid.plants.ThreeTank
_convert_: all
# operating data and sampling (time unit: s)
x0: [0.0, 0.0, 0.0]
u_init: [0.0]
u_nom: [5.0e-06]
prbs_range: [0.0, 1.0e-05]
u_bounds: [0.0, .inf]
dt: 10.0
horizon: ${nlsysid.quick:20000.0,4000.0}
prbs_period: 500.0
# physical parameters: unit, provenance, meaning
A1: 0.0015  # m^2, derived: cross-section of tank 1 (sets the time scale)
c12: 0.0098725  # m^0.5/s, derived: orifice coefficient tank 1 -> 2 (includes 1/A)
c23: 0.010143  # m^0.5/s, derived: orifice coefficient tank 2 -> 3
c3: 0.00400706  # m^0.5/s, derived: outflow coefficient of tank 3
