# cmpx stability — the stability check of eqs 18-20 and Fig. 1.
defaults:
  - common
  - _self_

hydra:
  job:
    name: stability
