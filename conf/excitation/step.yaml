# Step u_init -> u_final at t_step (the paper's "u_nom" columns). null levels take the
# plant's u_init / u_nom. t_step_fraction (in [0, 1), instead of t_step) puts the step at that
# fraction of the record, for every plant: 0.25 gives a pre-step segment, so the input
# changes inside the record (at t_step = 0 it is constant: see README, excitation order).
_target_: nlsysid.signals.Step
u_init: null
u_final: null
t_step: 0.0
t_step_fraction: null
