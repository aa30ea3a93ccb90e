# cmpx bench — throughput benchmark.
defaults:
  - common
  - _self_

hydra:
  job:
    name: bench
