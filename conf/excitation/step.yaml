# Step u_init -> u_final at t_step (the paper's "u_nom" columns). null levels take the
# plant's u_init / u_nom.
_target_: nlsysid.signals.Step
u_init: null
u_final: null
t_step: 0.0
