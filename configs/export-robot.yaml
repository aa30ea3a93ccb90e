# cmpx export-robot — the arm alone as a model file (MJCF) and a robot=mjcf config naming it.
defaults:
  - common
  - _self_

# export.dir and export.name: configs/common.yaml.

hydra:
  run:
    dir: ${export.dir}   # the record of the export (.hydra/, export-robot.log) beside the files
  job:
    name: export-robot
