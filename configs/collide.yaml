# cmpx collide — compliant CMP vs a stiff controller hitting an unforeseen obstacle.
defaults:
  - common
  - _self_

hydra:
  job:
    name: collide
