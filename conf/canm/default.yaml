# The Δ0 reading (nlsysid.canm.CANMOptions; the module docstring gives the reasons).
_target_: nlsysid.canm.CANMOptions
point: final            # final | initial | start: the linearisation point P
lin_x0: plant           # plant | point: initial state of the linear response
normalisation: minmax   # minmax | none
band: 0.02              # settling band defining t_f
window: settling        # settling | horizon
n_regions: 10           # regions of an unstable point (Eqs. 6-7)
operating_inputs: null  # input levels of several operating points (Eq. 3)
eig_tol: 1.0e-06
rtol: 1.0e-10
