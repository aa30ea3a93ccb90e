# The database H (eq 22) and the generalizer F (eq 23) giving a new task's initial TP.
path: null             # a database file written by an earlier run
generalizer: gpr       # gpr (eq 23) | lwr (locally weighted regression, ref [1]) | mean (baseline)
lwr_bandwidth: 0.05    # m
gpr_restarts: 3
