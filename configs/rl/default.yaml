# `cmpx rl`: the TP weights (N x M = 25 x 7, eq 12) optimised by rollouts alone,
# black-box, on the learner's task, controller and cost e_p (eq 21); cmpx/rl/.
method: cmaes          # cmaes (pycma's CMA-ES) | pibb (PI^BB, Stulp & Sigaud 2012)
init: zero             # zero | database: the generalizer's estimate (eq 23) of the other holes' TPs in database.path, as cmpx loo starts
budget: 400            # rollouts per hole at most, the first execution of the initial TP included
population: 16         # samples per generation and hole (all holes' samples run as one batch)
# Initial exploration [Nm], the same for every weight: of the order of the
# learned TPs' weights (their rms over the committed ILC database is 2.4 Nm).
sigma0: 1.0
stop_at_e_c: true      # true: a hole stops at its first rollout with e_p <= learner.e_c; false: on to the budget
pibb_eliteness: 10.0   # h of PI^BB's weights exp(-h (J - min J) / (max J - min J))
pibb_covariance_rate: 1.0        # low-pass rate of the covariance update (1: the reward-weighted estimate as it is)
pibb_min_relative_variance: 0.01 # each variance at least this times the largest, against premature convergence
