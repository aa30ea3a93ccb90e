# Shared by every command's primary config. The schema comes first so that every
# group file and every override is merged onto typed nodes (cmpx/config.py);
# _self_ sits early and experiment last, so an experiment file overrides the rest.
defaults:
  - cmpx_schema
  - _self_
  - robot: lwr4
  - controller: compliant
  - learner: default
  - database: default
  - task: peg_in_hole
  - experiment: null

seed: 0
nthread: 0             # MuJoCo threads for the batch (0: all cores); results do not depend on it
resume: false          # true (with hydra.run.dir=<an interrupted run>): continue it
log:
  rate_hz: 100.0       # per-step MCAP logging rate (1000: every step)
  mcap: true
  progress: true       # progress line on stderr when it is a terminal

hydra:
  run:
    dir: results/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: results/${hydra.job.name}/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  help:
    app_name: cmpx ${hydra.job.name}
    header: "cmpx ${hydra.job.name}: see README.md and `cmpx --help` for the commands."
