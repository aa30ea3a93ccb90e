# The Panda database of results/panda/fig5: protocol (a)'s 13 holes at 1.5 kg,
# queries (x, y), learned with experiment=panda (robot=panda, its own e_c), which
# a run seeded from it needs too: `cmpx loo experiment=panda database=panda_fig5`.
defaults:
  - empty
  - _self_
path: ${cmpx_root:results/panda/fig5/runs/learn/database.npz}
learned_on: panda       # its runs' robot (the file predates the robot record)
generalizer: gpr
