# Exothermic CSTR with a cooling jacket (paper Eqs. 36-38; Morningred et al. 1992).
# Every field of nlsysid.plants.CSTR is listed, so `plant.<field>=value`
# overrides it; the values mirror the class defaults (tests/test_configs.py checks).
# quick=true shortens the horizon to a fifth.
_target_: nlsysid.plants.CSTR
_convert_: all
# operating data and sampling (time unit: min)
x0: [0.08235, 441.81]
u_init: [100.0]
u_nom: [102.0]
prbs_range: [90.0, 110.0]
u_bounds: [1.0e-06, 10000.0]
dt: 0.01
horizon: ${nlsysid.quick:10.0,2.0}
prbs_period: 0.25
# physical parameters: unit, provenance, meaning
q: 100.0  # l/min, recalled: feed flow
V: 100.0  # l, recalled: reactor volume
Caf: 1.0  # mol/l, recalled: feed concentration
Tf: 350.0  # K, recalled: feed temperature
Tcf: 350.0  # K, recalled: coolant inlet temperature (paper's Tc)
k0: 7.2e+10  # 1/min, recalled: pre-exponential factor
E_over_R: 9980.0  # K, derived: activation temperature E/R (original 1e4)
minus_dH: 200000.0  # cal/mol, recalled: heat of reaction -dH
rho: 1000.0  # g/l, recalled: density
Cp: 1.0  # cal/(g K), recalled: heat capacity
rho_c: 1000.0  # g/l, recalled: coolant density
Cp_c: 1.0  # cal/(g K), recalled: coolant heat capacity
hA: 700000.0  # cal/(min K), recalled: heat-transfer coefficient x area
