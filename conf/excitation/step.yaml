# Step u_init -> u_final at t_step (the paper's "u_nom" columns). null levels take the
# plant's u_init / u_nom. t_step_fraction (in [0, 1), instead of t_step) puts the step at that
# fraction of the record, for every plant: 0.25 gives a pre-step segment, so the input
# changes inside the record (at t_step = 0 it is constant: see README, excitation order).
# Each field takes one value shared by every input or a list, one per input
# (excitation.t_step=[2.0,8.0]); +excitation.inputs=[V] steps only the listed inputs (indices
# or names) and holds the others at u_init.
_target_: nlsysid.signals.Step
u_init: null
u_final: null
t_step: 0.0
t_step_fraction: null
