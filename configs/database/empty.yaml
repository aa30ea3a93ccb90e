# The database H (eq 22) and the generalizer F (eq 23) giving a new task's initial TP.
# This option seeds nothing: loo learns protocol (a) first, expand starts empty.
# The other options of this group (database=<option>) each name a committed
# database, resolved against the checkout (${cmpx_root:...}, cmpx/seeding.py).
path: null             # a database file written by an earlier run; null: start empty
learned_on: null       # the robot.name of a database file that predates the robot record (null: unknown)
generalizer: gpr       # gpr (eq 23) | lwr (locally weighted regression, ref [1]) | mean (baseline)
lwr_bandwidth: 0.05    # m, Gaussian width of the locally weighted regression (the holes' spacing)
gpr_restarts: 3        # restarts of the GP hyper-parameter optimiser
