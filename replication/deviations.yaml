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
  why: "only 9980 K reproduces the paper's three numbers: (0.08235, 441.81) at qc = 100 and T = 440.31 K at qc = 102 (plants.md §2); the equations are right either way: with 1.0e4 K our simulator reproduces DaISy 98-002, an independent simulation of the same CSTR, to 98.1 % (Ca) and 98.5 % (T) fit, with 9980 K to 53 % and 80 % (nlsysid-crosscheck, replication/crosscheck)"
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
- id: eval_free_run_test_samples
  topic: what Table 4's RMSE scores
  paper: "Eq. 53 RMSE over N samples of y_True - y_pred; a random 70/30 split of Z^N (Eqs. 29-31); whether y_pred is a free run or a one-step prediction is not said"
  ours: "paper protocol: the model is fitted on the random 70 % of the samples only and simulated freely (from the record's initial state under its whole input); RMSE is taken over the other 30 % of the samples of that free run, after the method's warm-up samples (N3ARX lags)"
  why: "free-run simulation is the standard validation of identified dynamic models (design.md decision 6); a one-step prediction of a 0.01-s-sampled record is trivially accurate"
- id: eval_holdout_protocol
  topic: evaluation protocol (addition)
  paper: "only the random 70/30 split of one record, so test samples interleave with training samples"
  ours: "every table and verdict is also given under the holdout protocol: train on the whole record, score the free run on a fresh excitation (another PRBS draw; for a step, another final level inside the PRBS range, at least a quarter of the range away)"
  why: "interleaved test samples measure interpolation, not generalisation; the holdout protocol shows whether the paper's conclusions survive an honest test"
- id: eval_seeds
  topic: seeds and spread
  paper: "one number per cell, no repetitions"
  ours: "mean ± sample std over seeds 0, 1, 2 (paper and holdout grids; the seed draws the PRBS, the split and the N3ARX/NL2SQ initialisation); the ablations at seed 0; a seed whose free run diverged counts as RMSE = inf when ranking methods"
  why: "a single realisation cannot tell a method's advantage from luck; diverging must not be hidden by averaging only the good seeds"
- id: eval_best_method
  topic: best choice for system identification (Tables 5-6)
  paper: "the method with the least RMSE (Figs. 12-13), among kSINDYc, NL2SQ and N3ARX"
  ours: "the paper method with the lowest mean test RMSE over seeds (a diverged or failed seed = inf); SINDYc is a baseline, not a candidate; the seeds each method won are reported"
  why: "the paper's rule, made explicit for several seeds"
- id: eval_claim_thresholds
  topic: reading the paper's qualitative claims
  paper: "'does not mimic', 'acceptable RMSE', 'satisfactory', 'requires large training data' without numbers"
  ours: "a model mimics the plant / is acceptable when its mean test fit % = 100 (1 - NRMSE) is at least 90; a method's data need is the smallest training fraction from which on its fit stays >= 90 %; Δ0 agrees within 10 % of the printed value, an operating point within 1 % per coordinate (nlsysid/replication/rules.py, agreement.py)"
  why: "a verdict needs a rule fixed before the runs; fit % is scale-free, so one threshold serves all five plants"
- id: sindyc_baseline
  topic: plain SINDYc baseline (addition)
  paper: "SINDYc (Eq. 9) discussed but not run; Table 2 compares it qualitatively"
  ours: "SINDYc on a polynomial library of degree 2 over [x, u] with the same derivatives, scaling, STLSQ and λ sweep as kSINDYc (nlsysid/identify/sindyc.py)"
  why: "the claim 'kSINDYc needs fewer terms than SINDYc' (Table 2, Remark 3) needs SINDYc run on the same data"
- id: ksindyc_lambda
  topic: kSINDYc sparsity knob λ
  paper: "a coarse sweep of λ in (λ_min, λ_max], 0 < λ ≤ 10 (Algorithm 1); the selection criterion is 'minimum error and maximum convergence rate'"
  ours: "coarse log grid (11 values) on (1e-4, 10] then a fine grid (8) around the best, on column-scaled regressors; each distinct support scored by its free-run simulation error on the training samples; the sparsest within 1 % + 1e-3 (relative) of the best"
  why: "the paper names no error; the free-run error on training data is the one that matches the evaluation, and scaling makes one λ range fit plants whose variables span 1e-10 to 1e10"
- id: n3arx_structure
  topic: N3ARX regressors and size
  paper: "Eq. 27: y(t-1..t-n), u(t..t-m); one hidden ReLU layer; hidden nodes 'chosen iteratively'; lags not given"
  ours: "input delay nk = 1 (u(t-1) ... ), increment form y(t) = y(t-1) + net, na = nb and the width chosen from {1, 2, 3} x {8, 16, 32} by free-run RMSE on the last 20 % of the training samples; Adam on the one-step loss with early stopping on the validation free-run RMSE (nlsysid/identify/n3arx.py)"
  why: "u(t) carries no information about y(t) of a sampled strictly proper plant under zero-order hold; the search replaces the paper's unspecified iteration with a reproducible rule"
- id: nl2sq_parameters
  topic: NL2SQ free parameters and start
  paper: "Levenberg-Marquardt on the process parameters; which parameters and initial guesses is not said"
  ours: "three-tank c12, c23, c3; CSTR hA, k0, E/R; HE UA; bioreactor mu_max, Km, K1; column alpha; started from the true values perturbed by ±30 % (seeded); output-error residuals of the free run at the training samples; MINPACK lm with sensitivity Jacobian"
  why: "a grey-box fit started at the truth is a tautology; a fixed relative perturbation tests the optimiser, not luck"
- id: ablations
  topic: data-size and noise ablations (additions)
  paper: "Remark 1-3 assert data needs; no noise is studied"
  ours: "data size: the first 5, 10, 20, 30, 50, 70, 100 % of a PRBS training record, holdout protocol; noise: white measurement noise at 40, 30, 20 dB SNR on the training and test records (scored against the noise-free output), holdout protocol, PRBS; one seed"
  why: "Remarks 1-3 are claims about data needs and robustness that only an ablation can test; the holdout protocol keeps the test set fixed while the training data shrink"
- id: figures_layout
  topic: Figs. 2-11
  paper: "true and learned responses (one realisation, training data)"
  ours: "the free run of every method at seed 0 under the paper protocol over the whole record on one axis with y_True; the y-range is the true response's ±35 %, a prediction leaving it is flagged in the legend, a diverged one listed but not drawn; Figs. 12-13 add the paper's points as open markers and our spread as error bars"
  why: "all methods on the paper's axes, without one diverging model hiding the others"
- id: operating_point_columns
  topic: operating point of Tables 5-6 for the column
  paper: "(x_D, x_B) = (0.775, 0.225)"
  ours: "compared with our first and last stage (x_1, x_9) at the CANM linearisation point (steady state under u_nom); for the other plants every state"
  why: "the paper prints only the distillate and bottoms compositions of the 9 states"
- id: timing_language
  topic: computation times (Remarks 1, 3)
  paper: "execution times in MATLAB"
  ours: "fit times of our Python implementations (numpy/scipy/pysindy/torch CPU) on the measuring machine"
  why: "the paper's code is not available; the verdicts on speed compare our implementations only"
- id: nl2sq_jacobian
  topic: NL2SQ Jacobian (Eq. 23)
  paper: "§3.2: 'the gradients of the process are calculated using automatic differentiation'"
  ours: "forward sensitivities: the state and dx/dtheta integrated as one stacked ODE (dS/dt = A S + df/dtheta, A the plant's analytic Jacobian, df/dtheta by forward differences of rhs at fixed state), the sensitivities left out of LSODA's error test (CVODES' default); one integration per residual and Jacobian (nlsysid/identify/sensitivity.py)"
  why: "the residual is the output of an adaptive Fortran integrator, which automatic differentiation cannot trace; the variational equations give the derivative of the continuous model to integration accuracy (checked against central differences of tightly integrated runs to 1e-5) at one integration instead of 1 + p"
- id: nl2sq_numerics
  topic: NL2SQ residual scaling, parameterisation and trust region
  paper: "Eqs. 18-26: r_j = phi(x, t_j) - y_True(j); LM with damping mu; no scaling, parameterisation or starting damping given"
  ours: "r_j divided by the std of the training output; parameters with a finite lower bound lo enter as theta = lo + (theta0 - lo) exp(q) (k0 = 7.2e10 and E/R = 9980 get columns of comparable size and positivity or alpha > 1 always holds); scipy least_squares method lm (MINPACK) with an isotropic first trust radius of 0.3 in q (x_scale = 0.003) instead of MINPACK's 100; ftol = xtol = gtol = 1e-8; trf when bounds are asked for"
  why: "a ±30 % error in E/R alone changes the CSTR rate about 900-fold (exp(0.3 E/(R T)), E/(R T) ≈ 22.6), so a large first step lands on kinetics where the reactor is extinct or runs away and the output no longer depends on k0 and E/R; on the CSTR (default grid, seed 0, the 8 sign patterns of a ±30 % start) MINPACK's own scaling converged in 6 of 8, a first radius of 1.0 in 7 of 8, 0.3 in 8 of 8 (and in 8 of 8 for data seeds 1 and 2), final relative errors < 1e-6"
- id: cascaded_tanks_structure
  topic: Cascaded Tanks grey-box model (real-data study; an addition)
  paper: "not in the paper; the benchmark's technical note (Schoukens et al. 2016, Eqs. 1-2): x1' = -k1 sqrt(x1) + k4 u, x2' = k2 sqrt(x1) - k3 sqrt(x2), y = x2, plus an upper-tank overflow and a 10 V sensor clip, no parameter values"
  ours: "x1' = -k1 sqrt(x1) + k4 (u - u0) - q1, x2' = k2 sqrt(x1) - k3 sqrt(x2 + h0) + k5 q1 - q2, y = min(x2, 10 V); q1, q2 smooth weirs (rate 1/s, width 0.02 V, softplus) at x1_max and x2_max; sensor offset h0 and pump offset u0 estimated; k2 held (x1's scale is not identifiable from y); all values chosen initial guesses, estimated on the estimation record"
  why: "the sensors are uncalibrated (offsets) and the lower tank also saturates near the top. Exploratory fits (estimation-record RMSE / test RMSE, V): plain Eqs. 1-2 with estimated x0 0.59 / 0.65; + upper overflow 0.48 / 0.52; + sensor offset h0 0.30 / 0.36; + pump offset u0 0.29 / 0.34; + lower overflow 0.24 / 0.31. Each addition was kept because it lowered the estimation-record RMSE; those exploratory runs also printed the test RMSE, so the choice of structure was not blind to the test record"
- id: cascaded_tanks_protocol
  topic: Cascaded Tanks protocol and initial state
  paper: "benchmark: same unknown initial state for both records; RMSE over all 1024 test samples; nonlinear-benchmarks 1.0.1 scores the last 974 and lets a model use test.y[:50]"
  ours: "two scores per model. The benchmark's figure: a free run of all 1024 test samples, no test output used (the grey box's x(0), and the state-space models' from it, estimated on the estimation record; ARX/N3ARX take their first lagged outputs from the estimation record's start). The nonlinear-benchmarks convention (see cascaded_tanks_nb_score): the state fitted to test samples 0-49 only, a second free run scored on 50-1023"
  why: "the benchmark's own definition for the first; the second is how nonlinear-benchmarks scores and how several published baselines are quoted"
- id: cascaded_tanks_greybox_fit
  topic: NL2SQ on the Cascaded Tanks (clipped samples, start values)
  paper: "NL2SQ (LM on the simulation error) from one start"
  ours: "residuals at the 48 clipped estimation samples (y >= 9.99 V) left out; NL2SQ (estimate_x0=True, LSODA sensitivities) started from a multi-start (4 starts) RK4 output-error pre-fit of the same model and initial state, then polished (max 20 evaluations)"
  why: "NL2SQ's residual is C x, without the sensor clip; one LSODA sensitivity solve over 1023 input intervals takes seconds, a multi-start with it minutes per start; the model has several local minima"
- id: cascaded_tanks_ksindyc_states
  topic: kSINDYc/SINDYc on the Cascaded Tanks (unmeasured upper tank)
  paper: "kSINDYc regresses on measured states"
  ours: "x1 from the NL2SQ-fitted grey box's free run (from its estimated x0), x2 the measured level (PCHIP between samples) on a 16x refined grid (u held), samples within one interval of a clipped measurement not trained on; key terms sqrt(x1), sqrt(x2 + h0), q1(x1), q2(x2) with the fitted plant's h0 and overflow levels; the simulated output is clipped at 10 V (the sensor); the test free run is computed on the refined grid"
  why: "the upper level is not measured; the input changes every sample while the method differentiates per input segment; the free run's evaluation budget is per sample"
- id: ksindyc_derivatives
  topic: kSINDYc/SINDYc time derivatives (X-dot of Eqs. 11, 15)
  paper: "X-dot used in Eq. 11; how it is obtained is not stated"
  ours: "pysindy FiniteDifference (order 6, non-uniform formula) per zero-order-hold input segment, on the training samples only (the paper protocol's random 70 % sub-grid) plus the segment's closing sample; the one-sided-stencil rows at segment ends are dropped or kept, whichever gives the smaller free-run training error (drop_endpoints='auto')"
  why: "the derivative jumps at every input switch, so a stencil across one is wrong by O(1); test samples must not be read; segment-end rows carry 1e-3-1e-1 relative errors (dropping them recovers the exact structure of three-tank, CSTR and heat exchanger) but on the distillation column they are the only record of the fast tray response (tray time constants ≈ the 0.1 min sample time)"
- id: ksindyc_scaling
  topic: kSINDYc/SINDYc regression scaling and the meaning of λ
  paper: "λ in (0, 10] on the raw regression (Eq. 17)"
  ours: "library columns divided by their RMS and each derivative by its RMS before STLSQ; λ thresholds the scaled coefficients (the RMS contribution of a term relative to its equation's RMS derivative); coefficients reported in physical units"
  why: "the plants' variables span 1e-10 (Arrhenius factor) to 1e10 (k0): one unscaled threshold cannot be meaningful for every plant and equation (pysindy #477)"
- id: ksindyc_stlsq_solver
  topic: STLSQ ridge steps
  paper: "STLS: least squares, threshold, least squares on the survivors"
  ours: "pysindy STLSQ with the SVD ridge solver, alpha = 1e-12 relative to unit-RMS columns, unbias=True (final OLS on the support)"
  why: "the libraries are ill-conditioned (cond ≈ 2e7 for the CSTR: T varies ±2 % around 440 K); the default Cholesky solve squares the condition number and loses the true support, alpha = 0 lets the pseudo-inverse spread weight over exactly dependent columns (the bioreactor's data lie on X + Yxs S = Yxs Sin)"
- id: n3arx_linear_term
  topic: N3ARX map and training (beyond n3arx_structure)
  paper: "F a feed-forward network with one hidden ReLU layer, trained by gradient descent on the prediction error (Eq. 27)"
  ours: "F = y(t-1) + s [W2 relu(W1 phi + b1) + b2 + L phi]: one hidden ReLU layer plus a linear term L phi (MATLAB nlarx's LinearFcn), started exactly at the least-squares ARX solution (output layer zero); Adam (learning rate 3e-4, small so that the first steps do not throw the increment-form free run off the linear start) with cosine learning-rate decay, L2 weight decay 1e-3 on W1, W2 only; early stopping on the validation free-run RMSE (last 20 % of the training samples, checked every 4 epochs, patience 60, epoch 0 included); the chosen recipe refitted on all training samples (kept unless its training free run diverges); optional fine-tuning on truncated-rollout simulation error by Adam, or on the whole training free run's error by Levenberg-Marquardt with the exact free-run Jacobian (finetune_solver: lm; off by default); optional Levenberg-Marquardt training instead of Adam (solver: lm, MATLAB trainlm's damping rule, same objective, start and early stopping, no refit; not used by the replication)"
  why: "one PRBS record covers a narrow tube of regressors; a plain one-step-trained ReLU network was a far worse simulator than ARX on three of five plants (free-run test RMSE 2-10x ARX of the same lags), and its test error jumped by up to 7x between epochs 5 and 10 without a learning-rate decay; the linear start, the decay to the linear term and free-run early stopping make 'no better than ARX' the fallback instead of divergence"
- id: narx_paper_mask_pairs
  topic: NARX training pairs under the random 70 % mask
  paper: "70 % of the samples, drawn at random, train (Eqs. 29-31)"
  ours: "ARX and N3ARX use a one-step pair (phi(t), y(t)) only when y(t) and its lagged outputs y(t-1..t-na) are all training samples (about 0.7^(na+1) of the record); inputs are known at every sample"
  why: "a pair whose regressor holds a test output would train on the test set"
- id: n3arx_search
  topic: N3ARX model-size search (supersedes the grid and check interval of n3arx_structure / n3arx_linear_term)
  paper: "the model size is chosen iteratively (not specified)"
  ours: "coordinate search: lags {1, 2, 3} at width 16, then widths 8 and 32 at the chosen lags (5 of the 9 grid points; search=grid trains all 9); the validation free run is checked every 4 epochs (was 2)"
  why: "N3ARX took 584 of the 790 s of fit time of the replication sweep (bench/RESULTS.md, replication, before this change; 258 of 475 s after); with the coordinate search and 4-epoch checks `python bench/bench_n3arx.py --seeds 0 1 2` gives N3ARX wins over ARX on 13 of the 15 PRBS hold-out cells, as the full grid did, and a slowest train + simulate of 10.8 s per plant (19.5 s with the full grid)"
- id: nl2sq_dfdtheta
  topic: NL2SQ sensitivity forcing (supersedes the df/dtheta part of nl2sq_jacobian)
  paper: "§3.2: 'the gradients of the process are calculated using automatic differentiation'"
  ours: "df/dtheta in closed form (Plant.rhs_param_derivative) for every parameter a plant lists in analytic_params, which covers every default grey-box parameter of the five paper plants; forward differences of rhs at fixed state for any other parameter (NL2SQ rhs_difference='analytic'; 'forward' keeps the differences everywhere)"
  why: "the closed form is exact and saves one rhs call per parameter at every right-hand-side evaluation: `python bench/bench_nl2sq.py` measured 1.18-1.38x faster fits than forward differences at the same solve counts (within one) and errors; tests/test_plants.py checks every closed form against central differences of rhs"
- id: cascaded_tanks_outlet_exponents
  topic: Cascaded Tanks outlet law (supersedes the square roots of cascaded_tanks_structure in the study)
  paper: "not in the paper; the benchmark's technical note (Eqs. 1-2) has Torricelli outflows k sqrt(h)"
  ours: "the study estimates the outlet-law exponents with the other grey-box parameters: outflows k1 x1^a1 (into the lower tank k2 x1^a1) and k3 (x2 + h0)^a3, a1 and a3 in (0, 2) (plant default 0.5, the technical note's model); the RK4 pre-fit fits every estimation sample through the model's 10 V clip (before: clipped samples left out), 4 starts x 150 evaluations (before 60); NL2SQ's polish estimates the exponents too, with no wall-clock budget (max_seconds=None), stopping on its evaluation count"
  why: "the residuals of the square-root model trend with the level (residual figure). Structures were chosen blind to the test record, on a chronological split of the estimation record (fit on samples 0-715 through the model's clip, score the free run on 716-1023, which holds the second overflow), 6 starts x 200 evaluations, RMSE fit / validation [V]: the previous model 0.209 / 0.314; + pump dead zone 0.215 / 0.458; + linear (laminar) lower outflow term 0.209 / 0.314 (term fitted to 0); + linear upper outflow terms 0.165 / 0.254; + exponents a1, a3 0.143 / 0.208 (a1 about 1.0, a3 about 0.72); + exponents + an input-fed share of the upper overflow 0.140 / 0.215. The exponents gave the lowest validation RMSE and were kept; the structures with both the exponents and the linear terms or a dead zone were not finished (machine time)"
- id: canm_mimo
  topic: CANM Δ0 of a MIMO plant
  paper: "§2: 'The simulations for the computation of nonlinearity CANM are restricted only to SISO systems'; no pairwise or aggregate definition"
  ours: "Δ0 per input-output pair j -> i: the excitation on input j alone (step u_init_j -> u_nom_j, or PRBS over input j's range drawn from the j-th child of the run's generator), every other input held at its initial level (the step's u_init, the plant's u_init for PRBS), Eqs. 2-8 applied to output i under the default reading (P 'final' = the steady state with input j at its final level and the others held); a pair whose linearisation at P has no path from u_j to y_i (every Markov parameter D_ij, (C A^k B)_ij, k < n_x, zero) or whose output stays constant is NaN with case and class 'no response'; aggregate Δ0 = the maximum over the responding pairs, classed by Eq. 8, its case the pairs' common Table 1 case (else 'mixed'), its t_f the maximising pair's; logged as canm/delta0 plus canm/delta0/<input>/<output> and tags canm_level/<input>/<output>; Eq. 3's operating_inputs is refused for MIMO"
  why: "Eqs. 2-8 are defined for one input and one output; exciting one input at a time keeps each pair's Δ0 the SISO measure (a decoupled 2x2 plant gives each diagonal pair its SISO Δ0, tested in tests/test_canm_mimo.py); the maximum because a plant is as nonlinear as its most nonlinear channel, and a mean would let weak or decoupled channels dilute a strongly nonlinear one; a pair without a path has no response for Eq. 2 to compare, so NaN rather than 0 (which would read as linear) or an error"
- id: dc_lv_configuration
  topic: distillation, LV configuration as a 2x2 plant (issue 24)
  paper: "MIMO left as future work (its Scope); the column is SISO (reflux L -> xD, boil-up V fixed)"
  ours: "distillation_lv: the same 9-stage Bequette column with inputs L and V and outputs xD and xB; at rest at L = 2.704, V = 3.204 (D = B = 0.5, xD = 0.7775, xB = 0.2225), step to (2.829, 3.329); PRBS L in [2.579, 2.829], V in [3.079, 3.329], a 2.5 min clock and an independent random stream per input"
  why: "chosen: the paper has no MIMO case. +-0.125 around the nominal point keeps D = V - L and B = L + F - V at or above 0.25 kmol/min (half nominal) at every PRBS corner, and the plant refuses inputs with D < 0 or B < 0; starting at the steady state (not the SISO column's uniform profile) makes each input's step a response from rest"
- id: cascaded_tanks_hybrid
  topic: Cascaded Tanks hybrid grey box
  paper: "not in the paper (issue 26: a small learned correction to the physical model)"
  ours: "a sparse correction c·φ(x,u), φ = [1, u, x1, x2, x1², x2², x1x2], added to the lower tank's balance, fitted by output error on the estimation record together with the grey-box parameters and x0; terms dropped one at a time (backward elimination), the number of terms chosen on fit 0-715 / validate 716-1023 of the estimation record (kept x1, x2², x1x2)"
  why: "output error, not a regression on the residual derivative: the upper level is not measured and the benchmark scores free runs; the validation split keeps the choice blind to the test record (validation RMSE 0.200 V with the correction, 0.208 V without; refitting the correction with the physical parameters held left it at zero, so the fit is joint)"
- id: cascaded_tanks_nb_score
  topic: Cascaded Tanks second score
  paper: "benchmark: RMSE over all 1024 test samples; nonlinear-benchmarks scores from sample 50 and lets a model use test.y[:50]"
  ours: "the second score (before: the last 974 samples of the same free run) is now the nonlinear-benchmarks convention: a state-space model's initial state is fitted by least squares to test samples 0-49 only (only that slice is passed in), then a second free run is scored on 50-1023; ARX/N3ARX take their lagged outputs from the first n_warmup <= 50 test samples"
  why: "the last 974 samples of a run started from the estimation record's state is not what nonlinear-benchmarks computes; its convention re-estimates the state from the initialisation window"
- id: cascaded_tanks_output_only_ksindyc
  topic: Cascaded Tanks kSINDYc from the measured output alone
  paper: "not in the paper (the paper's kSINDYc needs the full state)"
  ours: "the unmeasured upper level is a latent state: its first guess a unit-gain first-order lag of the pump voltage, τ chosen by the integral form of the lower-tank balance (35.6 s); kSINDYc with the default plant's key-term values selects and refines on the output only (select_on='output', output-error refinement of #22), x1 latent; the grey-box state estimate is never read"
  why: "issue 26 asks for kSINDYc without the grey-box state estimate; the measured output is the only signal the benchmark gives"
- id: realistic_protocol
  topic: the realistic protocol (issue 23)
  paper: "no measurement noise: every record is the noise-free simulation, and the paper's 70/30 split scores the model on samples of the record it was trained on"
  ours: "a third protocol beside paper and holdout: the holdout split (train on one realisation, test on a fresh one) of records measured with white noise at 30 dB SNR (protocol.snr_db) on every measured channel of both records; the free run is scored against the noise-free output; experiment=realistic, seeds 0-2, the holdout grid's plants, excitations and methods"
  why: "noise-free records with the exact model structure make the comparison degenerate (NL2SQ, given the true equations, is best in every cell with RMSEs near machine precision), so the paper's claims about which method suits a plant cannot be told apart from artefacts of exact simulation; 30 dB is the middle of the noise ablation's 40-10 dB range, well inside the range where kSINDYc's and SINDYc's noise-robust defaults switch on (an estimated SNR below 60 dB); the realistic verdicts are reported beside the paper-protocol ones, never in their place"
