# Every place where nlsysid departs from the paper, with the reason.
# One entry per deviation: id, topic, paper (what it prints), ours (what we do), why.
# Append-only list (several modules contribute); the report renders it as a table.
- id: three_tank_params
  topic: three-tank parameters
  paper: "c12, c23, c3, A1 from ref. [43] (not given)"
  ours: "A1 = 1.5e-3 m^2, c12 = 9.8725e-3, c23 = 1.01430e-2, c3 = 4.00706e-3 m^0.5/s (derived)"
  why: "[43] unreadable; derived so that (0.914, 0.80, 0.692) m is the steady state at 0.5e-5 m^3/s and the 2 % settling time is about 5000 s (plants.md §1)"
- id: three_tank_root
  topic: three-tank signed root
  paper: "sqrt(h1-h2), sqrt(h2-h3), sqrt(h3)"
  ours: "sgn(d) sqrt(|d|), continued linearly for |d| < 1e-6 m"
  why: "the tanks start empty, where sqrt has an infinite slope; the linear piece keeps the analytic Jacobian finite for the stiff solver"
- id: three_tank_prbs_range
  topic: three-tank PRBS range
  paper: "text: ±10 % of u_nom; Table 6: (0-1)e-5 m^3/s"
  ours: "(0-1)e-5 m^3/s"
  why: "Fig. 3's h3 band (0-1.5 m) fits (0-1)e-5, not ±10 % (plants.md §0)"
- id: cstr_E_over_R
  topic: CSTR activation temperature
  paper: "parameters from ref. [44]"
  ours: "E/R = 9980 K (original Morningred value 1.0e4 K)"
  why: "only 9980 K reproduces the paper's three numbers: (0.08235, 441.81) at qc = 100 and T = 440.31 K at qc = 102 (plants.md §2)"
- id: cstr_initial_input
  topic: CSTR step
  paper: "initial and nominal state (0.08235, 441.81) with u_nom = 102 l/min"
  ours: "start at the qc = 100 l/min steady state (0.08235, 441.81) and step qc to 102"
  why: "(0.08235, 441.81) is the steady state at qc = 100, not 102; the PRBS range 90-110 is ±10 % of 100"
- id: cstr_key_term
  topic: CSTR key term
  paper: "Table 3 prints e^(u/RT)"
  ours: "exp(-E/(R T))"
  why: "garbled print; the Arrhenius factor of Eqs. 36-37"
- id: he_sign
  topic: heat-exchanger coolant balance
  paper: "Eq. 39: dTco/dt = 2/Mc [Fc (Tci - Tco) - UA dTlm / Cpp]"
  ours: "+ UA dTlm / Cpc"
  why: "with the printed sign both streams lose heat; energy is not conserved"
- id: he_params
  topic: heat-exchanger parameters
  paper: "from ref. [46] (not given); (115, 150) °F called steady and initial state"
  ours: "Tci = 40, Tpi = 150 °F, Cp = 1, Fp = 2.66287 lbm/min, UA = 8.88031 Btu/(min °F), Mc = Mp = 100 lbm (all derived or chosen); (115, 150) is the initial state only"
  why: "no source parameters; (115, 150) and (47.018, 44.58) cannot both be steady states of one constant-UA plant (plants.md §3)"
- id: he_key_term
  topic: heat-exchanger key term
  paper: "log((Tpo-Tci)/(Tpi-Tco))"
  ours: "1/log((Tpo-Tci)/(Tpi-Tco)) and its products with the states"
  why: "the log divides the end-difference gap in UA dTlm; the reciprocal and its state products span dTlm exactly"
- id: bio_key_term
  topic: bioreactor key term
  paper: "Table 3 prints mu_max/(K1 S)"
  ours: "Haldane fraction S/(Km + S + K1 S^2) (and its product with X)"
  why: "garbled print; the growth rate of Eq. 45"
- id: bio_operating_point
  topic: bioreactor operating point
  paper: "(X, S) = (1.547, 0.138) at D = 0.27"
  ours: "(1.5468, 0.1330)"
  why: "S = 0.138 is off the steady-state line X = Yxs (Sin - S); 0.133 is the steady state"
- id: dc_condenser
  topic: distillation condenser balance
  paper: "Eq. 47: M_D dx1/dt = V_R (y2 - y1)"
  ours: "V_R (y2 - x1)"
  why: "total condenser; the printed form drives xD to 0.302 instead of 0.775 (plants.md §5)"
- id: dc_initial_state
  topic: distillation initial state
  paper: "(xD, xB) = (0.005, 1.05)"
  ours: "uniform profile x_i = zF = 0.5 on all 9 stages"
  why: "x > 1 is unphysical; a column filled with feed is a defensible start-up state"
- id: dc_structure
  topic: distillation structure
  paper: "9 stages, feed stage and boil-up not given"
  ours: "NF = 5, V = 3.204 kmol/min (D = B = 0.5)"
  why: "derived: only NF = 5 and V = 3.204 give xD = 0.7775, xB = 0.2225 at L = 2.704"
- id: dc_key_term
  topic: distillation key term
  paper: "Table 3 prints xx/(1+(x-1)^x)"
  ours: "alpha x_i / (1 + (alpha - 1) x_i) for every stage"
  why: "garbled print; constant-relative-volatility equilibrium"
- id: sample_times
  topic: sample time and horizon
  paper: "Ts = 0.01 s for all case studies"
  ours: "per plant in its native unit: three-tank 10 s over 20000 s; CSTR 0.01 min over 10 min; heat exchanger 0.1 min over 60 min; bioreactor 0.02 h over 30 h; column 0.1 min over 100 min"
  why: "the plants run in s, min and h with settling times from 1.5 min to 5000 s; one Ts cannot fit all. Each grid has 600-2000 samples covering several settling times"
- id: prbs_clock
  topic: PRBS clock period and kind
  paper: "not given"
  ours: "random binary sequence (fair coin per clock interval, seeded), clock 500 s (three-tank), 0.25 min (CSTR), 1.5 min (HE), 1 h (bioreactor), 2.5 min (column): 30-40 clock intervals per record"
  why: "chosen near a tenth to a sixth of each plant's settling time so that a record holds about 10-20 switches (with half as many intervals some seeds gave only 2-3 switches), both fast transients and near-steady plateaus"
- id: canm_reading
  topic: CANM Δ0 reading (Eqs. 2-8)
  paper: "linearisation point P, initial state of y_lin, normalisation, settling band and window for PRBS not defined; ref. [23] unreadable"
  ours: "default reading point=final (steady state under u_nom), lin_x0=plant (y_lin starts at the plant's x0), normalisation=minmax (min-max of y_true over the window applied to both responses), band=0.02, window=settling (t_f; t_cycle if marginal; the whole record for PRBS); the stability case from the Jacobian's eigenvalues at P (relative tolerance 1e-6); unstable: 10 equal regions, each linearised (affine) at the true state at its start"
  why: "chosen on physical grounds, not to match the printed values: P is the nominal operating point of Case (i); both models run the same experiment; Δ0 must not depend on the output's unit or offset. Every other reading is an option of CANMOptions and `nlsysid-canm --search` lists them all beside Tables 5-6 (see src/nlsysid/canm.py)"
- id: canm_prbs_window
  topic: CANM under PRBS
  paper: "Table 6 gives Δ0 under PRBS without saying over which window or about which point"
  ours: "window = the whole PRBS record; point final = steady state under u_nom (the nominal point Table 6 lists), initial = under the plant's u_init; the PRBS realisation is seeded (Δ0 varies with the seed; bench/RESULTS.md gives the spread)"
  why: "a PRBS response never settles, so there is no settling time to integrate to"
