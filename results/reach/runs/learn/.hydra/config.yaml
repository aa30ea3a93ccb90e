seed: 0
nthread: 0
engine: auto
resume: false
robot:
  name: lwr4
  module: cmpx.sim.lwr4
  rated_payload: 7.0
  joint_damping: 0.5
  frictionloss: 0.5
  armature: 0.1
  gravcomp: true
  timestep: 0.001
  file: null
  flange: null
  joints: null
  torque_limits: null
  posture: null
controller:
  name: compliant
  kp_pos: 500.0
  kp_rot: 30.0
  damping_ratio: 1.0
  ki: 0.0
  kn: 1.0
learner:
  n_kernels: 25
  forgetting: 0.995
  alpha_t: 20.0
  beta_t: 20.0
  alpha_r: 0.0
  beta_r: 0.0
  kernel_width: null
  e_c: 16.7431
  max_epochs: 20
  stop_at_e_c: true
  reset_covariance: true
  max_covariance: 1.0
  q_filter_cutoff: null
  q_filter_order: 2
database:
  path: null
  learned_on: null
  generalizer: gpr
  lwr_bandwidth: 0.05
  gpr_restarts: 3
task:
  name: reach
  goals: null
  grid:
    min:
    - 0.45
    - -0.15
    - 0.22
    max:
    - 0.65
    - 0.15
    - 0.42
    counts:
    - 3
    - 4
    - 3
  only: null
  order: null
  start:
  - 0.42
  - 0.0
  - 0.42
  peg_size: 0.02
  tool_mass: 1.5
  tool_masses: null
  t_move: 2.0
  t_hold: 0.5
  durations: null
  dmp:
    n_kernels: 25
    alpha_z: 48.0
    beta_z: 12.0
    alpha_s: 2.0
log:
  rate_hz: 100.0
  mcap: true
  scene: true
  progress: true
noise:
  position_std: 5.0e-05
  velocity_std: 0.002
  friction_spread: 0.1
collide:
  hole: 12
  at: 0.7
  thickness: 0.015
  width: 0.12
  above_path: 0.08
  solref:
  - 0.02
  - 1.0
  solimp:
  - 0.9
  - 0.95
  - 0.001
  - 0.5
  - 2.0
  friction: 0.3
  max_epochs: 20
  stiff_kp_pos:
  - 2500.0
  - 3000.0
  - 4000.0
  - 5000.0
  impact_window: 0.05
stability:
  band_low: 0.1
  band_high: 50.0
  axis: z
  amplitude: 20.0
  amplitude_rot: 1.2
  chirp_duration: 12.0
  chirp_f0: 0.05
  chirp_f1: 12.0
  bandwidth: 50.0
bench:
  sizes:
  - 13
  - 52
  - 130
  steps: null
  naive_steps: 400
  repeats: 5
render:
  run: null
  hole: 0
  tool_mass: null
  duration: null
  epoch: last
  format: mp4
  fps: 25.0
  width: 640
  height: 480
  azimuth: 90.0
  elevation: -10.0
  distance: 0.9
rl:
  method: cmaes
  init: zero
  budget: 400
  population: 16
  sigma0: 1.0
  stop_at_e_c: true
  pibb_eliteness: 10.0
  pibb_covariance_rate: 1.0
  pibb_min_relative_variance: 0.01
export:
  dir: null
  name: null
