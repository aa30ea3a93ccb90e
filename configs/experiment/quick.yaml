# @package _global_
# A reduced task for smoke tests and quick trials: three holes, a short movement.
task:
  only: [0, 6, 12]
  t_approach: 1.0
  t_insert: 0.8
  t_hold: 0.2
learner:
  max_epochs: 5
