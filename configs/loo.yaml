# cmpx loo — protocol (b): every hole learned from the estimate of the other holes' TPs.
defaults:
  - common
  - _self_

hydra:
  job:
    name: loo
