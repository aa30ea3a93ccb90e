# @package _global_
# The paper's experiment (Figs 4 and 5) on the Franka Emika Panda (robot=panda).
# The holes and the start pose are the paper's (configs/task/peg_in_hole.yaml):
# the Panda reaches all of them with the peg down, every joint well inside its
# limits (tests/test_panda.py checks it), so they are kept, and the Panda is
# compared with the LWR-4 on the same task.
defaults:
  - override /robot: panda
seed: 0
learner:
  # The threshold on e_p (eq 21), calibrated for the Panda once, on 2026-12-16, by
  # `python experiments/calibrate_e_c.py -- experiment=panda` (12 epochs of protocol
  # (a), never stopping): e_c = 22.9963 gives 5.00 epochs on average, as the paper's
  # Fig. 5(a); any value in [21.3884, 24.6042) gives the same counts. Frozen here.
  e_c: 23.00
