# The paper's claims as REPORT.md states them: the claim, where the paper makes it, and
# the rule that judges it ({fit_ok} is rules.FIT_OK). The rules are the claim_* functions
# of nlsysid/replication/claims.py and data_claims.py, one per key, in the report's order.
class_invariance:
  claim: The class of nonlinearity does not change with the excitation
  source: §4.2
  rule: For every plant, the Eq. 8 class of our mean Δ0 (over seeds) under the step equals
    the class under the PRBS. Δ0 is computed from the plant and the excitation alone, so the
    verdict is the same under both protocols.
ksindyc_high:
  claim: kSINDYc is the best method for highly nonlinear plants
  source: §4.2, Remark 3, Tables 5-6
  rule: 'On every plant the paper classes highly nonlinear (HE) and every plant × excitation
    we class high, kSINDYc has the lowest mean test RMSE of kSINDYc, N3ARX and NL2SQ (rank
    value: a diverged or failed seed counts as inf).'
n3arx_cstr_he:
  claim: N3ARX does not mimic the CSTR and the heat exchanger
  source: §4.2
  rule: In each of the four cells (CSTR, HE × step, PRBS) N3ARX's mean test fit % is below
    {fit_ok} (it does not mimic the plant).
fewer_terms:
  claim: kSINDYc needs fewer terms than SINDYc
  source: §3.1, §4.1, Table 2, Remark 3
  rule: In every plant × excitation cell kSINDYc's mean number of active terms (model/complexity)
    is below plain SINDYc's.
class_map:
  claim: 'The class → method map (mild: N3ARX, medium: NL2SQ, high: kSINDYc)'
  source: §4.2, Tables 5-6
  rule: 'In every plant × excitation cell our best method (lowest mean test RMSE of the three)
    is the one the paper''s map assigns to our CANM class: mild → N3ARX, medium → NL2SQ, high
    → kSINDYc.'
n3arx_trails:
  claim: N3ARX trails kSINDYc and NL2SQ in RMSE
  source: §4.2
  rule: In every plant × excitation cell N3ARX's mean test RMSE exceeds both kSINDYc's and
    NL2SQ's.
remark1_step:
  claim: 'Remark 1: N3ARX does not meet the acceptable limit at u_nom'
  source: Remark 1
  rule: On every plant N3ARX's mean step test fit % is below {fit_ok}.
remark1_prbs:
  claim: 'Remark 1 / §4.2: N3ARX predicts the PRBS response of all the examples with an acceptable
    RMSE'
  source: Remark 1, §4.2
  rule: On every plant N3ARX's mean PRBS test fit % is at least {fit_ok}.
remark1_data:
  claim: 'Remark 1: N3ARX requires a large training set'
  source: Remark 1
  rule: Data need = the smallest training fraction from which on the mean test fit % stays
    ≥ {fit_ok} (inf if never). On a majority of ablated plants N3ARX's data need is strictly
    larger than both kSINDYc's and NL2SQ's.
remark1_time:
  claim: 'Remark 1: N3ARX has the longest computation time'
  source: Remark 1, §4.2
  rule: In every plant × excitation cell N3ARX's mean CPU time of the fit (process CPU, all
    threads; time/fit_cpu_s) exceeds kSINDYc's and NL2SQ's. Wall time is shown beside it but
    does not decide, as it counts whatever else the machine ran.
remark2_nl2sq:
  claim: 'Remark 2: NL2SQ is satisfactory for mild and medium nonlinear systems'
  source: Remark 2
  rule: In every plant × excitation cell our CANM classes mild or medium, NL2SQ's mean test
    fit % is at least {fit_ok}.
remark2_knowledge:
  claim: 'Remark 2: NL2SQ requires knowledge of the process parameters and operating region'
  source: Remark 2
  rule: Given an imperfect model (one parameter it does not estimate fixed 20 % off
    either way, or one mechanism simplified; experiments mismatch_param and
    mismatch_mechanism, holdout protocol, PRBS), NL2SQ's mean test RMSE is no better than
    the best black-box method's (kSINDYc, N3ARX, SINDYc) on the same records in a
    majority of plant × mismatch cells. With the exact model NL2SQ is best everywhere, so
    this is what its need for knowledge costs.
remark2_data:
  claim: 'Remark 2: NL2SQ crashes with less measured I-O data'
  source: Remark 2
  rule: At the smallest training fraction of the data-size ablation NL2SQ fails, diverges
    or has a mean test fit % below {fit_ok}, on a majority of ablated plants.
remark3_time:
  claim: 'Remark 3: kSINDYc is computationally attractive'
  source: Remark 3, Table 2
  rule: In every plant × excitation cell kSINDYc's mean CPU time of the fit (process CPU, all
    threads; time/fit_cpu_s) is below NL2SQ's and N3ARX's. Wall time is shown beside it but
    does not decide, as it counts whatever else the machine ran.
remark3_data:
  claim: 'Remark 3: kSINDYc requires less data'
  source: Remark 3, Table 2
  rule: Data need as for Remark 1. On a majority of ablated plants kSINDYc's data need is
    finite and not larger than NL2SQ's and N3ARX's.
