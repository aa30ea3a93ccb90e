# cmpx expand — protocol (c): the database starts empty and grows hole by hole in task.order.
defaults:
  - common
  - _self_

hydra:
  job:
    name: expand
