# Recursive regression of the torque primitive (eqs 12-15) and the stop rule (eq 21).
n_kernels: 25          # N
forgetting: 0.995      # lambda
alpha_t: 20.0          # eq 15
beta_t: 20.0           # eq 15
kernel_width: null     # null: h_i = 1/(c_{i+1}-c_i)^2; a number: the constant d of eq 5
# Threshold on e_p (eq 21, m summed over the 4001 steps: a mean error of 5.90 mm).
# Calibrated once, 2026-12-13, by `make calibrate` (experiments/calibrate_e_c.py):
# the value at which protocol (a) needs 5.00 epochs on average over the 13 holes
# at these defaults, seed 0 (the paper's Fig. 5(a)); any value in [23.05, 24.13)
# gives the same counts. Frozen here, not recomputed.
e_c: 23.59
max_epochs: 20
stop_at_e_c: true      # false: learn on to max_epochs (epochs still counts to the first e_p <= e_c)
reset_covariance: true # P = 1 at the start of every epoch
max_covariance: 1.0    # cap on P (not in the paper; null: eq 14 as printed) -- README, deviations
