# cmpx learn — protocol (a): every selected hole learned from an empty database.
defaults:
  - common
  - _self_

hydra:
  job:
    name: learn
