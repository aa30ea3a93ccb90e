# The LWR-4 database over tool masses of results/generalization: protocol (a)'s
# 13 holes at task.tool_masses=[0.5,1.5,2.5] kg (run `learn` of
# experiments/generalization.py), 39 entries, queries (x, y, tool_mass).
# `cmpx loo database=payload task.tool_masses=[0.5,1.5,2.5]` is its loo_gpr.
defaults:
  - empty
  - _self_
path: ${cmpx_root:results/generalization/runs/learn/database.npz}
learned_on: lwr4       # its runs' robot (the file predates the robot record)
generalizer: gpr
