# cmpx render — one execution of a run, drawn offscreen by MuJoCo, to MP4 or GIF.
defaults:
  - common
  - _self_

hydra:
  job:
    name: render
