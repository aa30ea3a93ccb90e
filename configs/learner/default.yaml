# Recursive regression of the torque primitive (eqs 12-15) and the stop rule (eq 21).
n_kernels: 25          # N
forgetting: 0.995      # lambda
alpha_t: 20.0          # eq 15
beta_t: 20.0           # eq 15
kernel_width: null     # null: h_i = 1/(c_{i+1}-c_i)^2; a number: the constant d of eq 5
e_c: 10.0              # threshold on e_p (eq 21); PROVISIONAL until calibrated (protocols issue)
max_epochs: 20
reset_covariance: true # P = 1 at the start of every epoch
