"""N3ARX and ARX side by side with SysIdentPy 0.9.0 (FROLS polynomial NARX, NARXNN).

Four parts, one process, same data for every method:

1. **Accuracy and time per plant x excitation at equal epochs** (:mod:`.accuracy`; the
   holdout records of an experiment job at seed 0, every fit seeded by that job's
   ``fit`` stream; a step is tested on another step level, a PRBS on a fresh
   realisation). Our N3ARX with
   its defaults (validation grid) chooses the lags and hidden width; every peer then gets
   the same lags, and NARXNN the same one-hidden-layer ReLU network (width as chosen),
   Adam, the same learning rate and batch size, and as many epochs ``E`` as our
   early-stopped training ran (``history_["epochs"]`` of the fixed-structure fit). Peers get
   the data standardised with our training statistics (their predictions are mapped
   back): neither SysIdentPy estimator scales by itself, and the three-tank input is of
   order 1e-5. SysIdentPy copies the first ``max_lag`` measured outputs into its
   predictions (anchors.md §3), so every method is scored on the same window: the test
   samples from ``max(our n_warmup_, peer max_lag)`` on.
2. **Time to quality** (:mod:`.quality`). NARXNN with that same recipe (lags, width, learning rate, batch,
   shuffled batches) trained for a ladder of epoch budgets ``E/4, E/2, E, 2E, 4E, 8E,
   16E``, climbing on by doubling (up to ``1024E``) while a rung costs less than
   ``CAP_RATIO`` (20) times our fixed-structure wall time and ``CAP_S`` (30 s); and
   SysIdentPy's documented recipe (docs, how-to "Create a NARX Neural Network": linear
   regressors ``Polynomial(degree=1)``, two tanh layers of 30, Adam with its default
   learning rate 0.01 and ``optim_params={"betas": (0.9, 0.999), "eps": 1e-05}``, the
   default batch of 100 unshuffled, 2000 epochs; our lags and seed), read at epochs 125,
   250, 500, 1000 and 2000 under the same cap. Each ladder is
   **one** call of SysIdentPy's own ``NARXNN.fit`` for the largest budget, its algorithm
   untouched: a wrapper around the instance's ``loss_batch`` counts batches, and at the end
   of a rung's epoch the clock is paused, the network free-runs the test record
   (``predict``) and the clock resumes. A rung's time is therefore the training seconds
   from the start of ``fit`` to that epoch plus that rung's ``predict``: what
   ``fit(epochs=k)`` + ``predict`` would take, with the same weights bit for bit (the rung
   ``E`` is checked against part 1's separate fit). Time-to-quality speed-up = time of the
   cheapest rung (either recipe) whose RMSE <= our N3ARX-fixed RMSE / our N3ARX-fixed time
   (fit + simulate); where no rung gets there it is a lower bound, the training seconds
   spent when the ladder was cut / ours. The same reading is made for our N3ARX trained
   by Levenberg-Marquardt (``solver="lm"``, same structure; its own table): the rungs
   are those above, read against the LM model's RMSE and time; and for that LM model
   fine-tuned by LM on the free-run error (``finetune_solver="lm"``, ``FT_STEPS`` = 50
   steps at most). Where the LM reading fails or holds by less than ``THIN`` (2) times
   the goal, it is repeated over ``SPREAD_SEEDS`` (5) seeds (each its own training and
   test records), and every cell states its training input's order
   of persistent excitation: a step record's input is constant (order 0), so the holdout
   test at another step level asks every black-box model for an extrapolation.
3. **A step inside the record** (:mod:`.inside`; not the paper's protocol): parts 1 and 2 again, with
   the same spread over seeds on every cell, on step records whose step comes at
   ``INSIDE`` (25 %) of the record (``Step(t_step_fraction=0.25)``), on the plants whose
   step changes the input, so the training input changes (the weight decay there is
   measured over seeds by ``bench.n3arx_decay``).
4. **Scaling** (:mod:`.scaling`): fit and simulate time of N3ARX (Adam and LM, at most 10 steps), ARX,
   NARXNN and FROLS (lags ``LAG``; for
   the networks width 16, 10 epochs of batch 128, no validation or early stopping so that
   only the per-sample cost is timed) against the number of samples, 1e3 ... 1e5 (a
   bioreactor PRBS record simulated that long), each time the fastest of
   ``SCALING_REPEATS`` (3) runs, with the log-log slope per method. Our free-run loops
   (numba) are loaded before any clock starts (``narx_loops.warm_up``).

Shared parts: :mod:`.cells` (the cells, their records, the score) and :mod:`.peers` (the
SysIdentPy estimators, the data scaling, the epoch ladder).

Run: ``python -m bench.peers_narx`` (about fifteen minutes on two cores; writes its
section of RESULTS.md and ``figures/narx_scaling.png``). ``--quick`` (small scaling
sizes) or ``--cells plant/exc ...`` only print.
"""
