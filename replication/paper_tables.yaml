# The paper's printed numbers, exactly as printed (Nonlinear Dynamics 2024,
# doi 10.1007/s11071-023-09258-0). Data only: never used to tune anything.
# Plant keys are nlsysid plant names; method keys nlsysid method names.
table4:  # test RMSE, "Comparison of RMSE for System identification"
  step:  # the paper's "u_nom" columns
    three_tank:     {ksindyc: 0.0050,    n3arx: 0.0569, nl2sq: 1.632e-6}
    cstr:           {ksindyc: 1.2954e-6, n3arx: 0.0160, nl2sq: 2.493e-4}
    heat_exchanger: {ksindyc: 4.311e-4,  n3arx: 0.2282, nl2sq: 4.2615}
    bioreactor:     {ksindyc: 0.00832,   n3arx: 0.0015, nl2sq: 0.00561}
    distillation:   {ksindyc: 3.314e-4,  n3arx: 0.0098, nl2sq: 5.212e-6}
  prbs:  # the paper's "u_prbs" columns
    three_tank:     {ksindyc: 0.0282,    n3arx: 0.0043, nl2sq: 0.0070}
    cstr:           {ksindyc: 0.0184,    n3arx: 3.2382, nl2sq: 0.0521}
    heat_exchanger: {ksindyc: 0.0322,    n3arx: 0.3154, nl2sq: 0.0403}
    bioreactor:     {ksindyc: 0.0102,    n3arx: 0.0049, nl2sq: 0.0065}
    distillation:   {ksindyc: 6.273e-3,  n3arx: 0.0054, nl2sq: 2.641e-5}
table5:  # "System identification from Δ0 for excitation input u_nom"
  three_tank:     {u: "0.5e-5 m^3/s",   operating_point: [0.914, 0.80, 0.692], delta0: 0.1123, level: mild,   best: nl2sq}
  cstr:           {u: "102 l/min",      operating_point: [0.0823, 441.81],     delta0: 0.68,   level: medium, best: ksindyc}
  heat_exchanger: {u: "40 lbm/min",     operating_point: [47.018, 44.58],      delta0: 0.9328, level: high,   best: ksindyc}
  bioreactor:     {u: "0.27 1/h",       operating_point: [1.547, 0.138],       delta0: 0.055,  level: mild,   best: n3arx}
  distillation:   {u: "2.704 kmol/min", operating_point: [0.775, 0.225],       delta0: 0.501,  level: medium, best: nl2sq}
table6:  # "System identification from Δ0 for excitation input u_prbs"
  three_tank:     {u: "(0-1)e-5 m^3/s",        operating_point: [0.914, 0.80, 0.692], delta0: 0.135, level: mild,   best: n3arx}
  cstr:           {u: "(90-110) l/min",        operating_point: [0.0823, 441.81],     delta0: 0.628, level: medium, best: ksindyc}
  heat_exchanger: {u: "(36-44) lbm/min",       operating_point: [47.018, 44.58],      delta0: 0.957, level: high,   best: ksindyc}
  bioreactor:     {u: "(0.1-0.3) 1/h",         operating_point: [1.547, 0.138],       delta0: 0.245, level: mild,   best: n3arx}
  distillation:   {u: "(2.435-2.972) kmol/min", operating_point: [0.775, 0.225],      delta0: 0.546, level: medium, best: nl2sq}
