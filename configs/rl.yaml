# cmpx rl — the TPs optimised by rollouts (CMA-ES or PI^BB) instead of learned by ILC.
defaults:
  - common
  - _self_

hydra:
  job:
    name: rl
