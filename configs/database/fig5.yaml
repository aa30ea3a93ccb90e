# The LWR-4 database of results/fig5: protocol (a)'s 13 holes at 1.5 kg
# (`make reproduce-fig5`), queries (x, y). `cmpx loo database=fig5` is the
# committed results/fig5/runs/loo_gpr; database.generalizer=mean, its loo_mean.
defaults:
  - empty
  - _self_
path: ${cmpx_root:results/fig5/runs/learn/database.npz}
learned_on: lwr4       # its runs' robot (the file predates the robot record)
generalizer: gpr
