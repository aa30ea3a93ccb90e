# Recursive regression of the torque primitive (eqs 12-15) and the stop rule (eq 21).
n_kernels: 25          # N of eq 12, kernels on the phase s
forgetting: 0.995      # lambda of eq 14, in (0, 1]
alpha_t: 20.0          # eq 15, gain on the position error (1/s^2)
beta_t: 20.0           # eq 15, gain on the velocity error (1/s)
# Gains on the orientation error in the feedback error (an extension of eq 15,
# not in the paper; docs/learner.md): 0 and 0 is eq 15 as printed, the position
# error only.
alpha_r: 0.0           # Nm/rad, on the orientation error e_o of eq 11
beta_r: 0.0            # Nm s/rad, on the angular-velocity error
# Kernel width d of eq 5. null: widths tied to the centre spacing,
# h_i = 1/(c_{i+1} - c_i)^2; the paper's printed d = 1 makes every kernel
# nearly flat on s in [exp(-alpha_s), 1] (a deviation from the paper).
kernel_width: null
# Threshold on e_p (eq 21, m summed over the 4001 steps: a mean error of 5.90 mm).
# Calibrated once, 2026-12-13, by `make calibrate` (experiments/calibrate_e_c.py):
# the value at which protocol (a) needs 5.00 epochs on average over the 13 holes
# at these defaults, seed 0 (the paper's Fig. 5(a)); any value in [23.05, 24.13)
# gives the same counts. Frozen here, not recomputed.
e_c: 23.59
max_epochs: 20         # executions per hole at most
stop_at_e_c: true      # true: stop at the first e_p <= e_c (the paper); false: learn on to max_epochs, every epoch recorded (epochs still counts to the first e_p <= e_c)
reset_covariance: true # P = 1 at the start of every epoch
# Cap on every P of eq 14 (not in the paper; null: eq 14 as printed). With
# forgetting, a kernel inactive for most of an epoch winds its P up by
# 1/lambda per step and then takes a near-unit gain; the cap keeps the
# paper's gains stable.
max_covariance: 1.0
# The between-epoch Q-filter of the robust law (configs/learner/robust.yaml,
# cmpx/qfilter.py): null is the paper's law, no filter.
q_filter_cutoff: null  # rad/s, of one pass of the zero-phase Butterworth
q_filter_order: 2      # Butterworth order of one pass (the two passes: |H|^2)
