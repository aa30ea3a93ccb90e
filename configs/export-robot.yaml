# cmpx export-robot — the arm alone as a model file (MJCF) and a robot=mjcf config naming it.
defaults:
  - common
  - _self_

export:
  dir: null        # required: writes <dir>/robot/<name>.xml (meshes in <name>_meshes/) and <dir>/robot/<name>.yaml
  name: null       # null: <robot.name>_file, so that `cmpx learn --config-dir <dir> robot=<name>` runs it

hydra:
  run:
    dir: ${export.dir}   # the record of the export (.hydra/, export-robot.log) beside the files
  job:
    name: export-robot
