# Shared by every command's primary config. The schema comes first so that every
# group file and every override is merged onto typed nodes (cmpx/config.py, which
# holds no values: every default is here or in a group file);
# _self_ sits early and experiment last, so an experiment file overrides the rest.
defaults:
  - cmpx_schema
  - _self_
  - robot: lwr4
  - controller: compliant
  - learner: default
  - database: empty
  - task: peg_in_hole
  - rl: default
  - experiment: null

seed: 0
nthread: 0             # MuJoCo threads for the batch (0: all cores); results do not depend on it
engine: auto           # the 1 kHz loop: native (C inside MuJoCo's step), numpy, or auto (native if a C compiler is found)
resume: false          # true (with hydra.run.dir=<an interrupted run>): continue it
noise:                 # drawn per seed (seed=...): sensor noise and joint friction
  position_std: 5.0e-5 # m, on the measured tip position
  velocity_std: 2.0e-3 # m/s, on the measured tip velocity
  friction_spread: 0.1 # relative std of each joint's friction loss, one draw per seed
robot:                 # the model-file route's keys (robot=mjcf, configs/robot/mjcf.yaml); null for an arm built by its module
  file: null           # an MJCF .xml or URDF .urdf
  flange: null         # the body or site the tool attaches to (null: from the file)
  joints: null         # the arm's joints (null: the hinge chain from the base to the flange)
  torque_limits: null  # Nm per joint (null: the file's ctrlrange x gear, forcerange or effort)
  posture: null        # rad per joint, the start posture (null: the keyframe `home`, else mid-range)
export:                # `cmpx export-robot` (cmpx/commands/export_robot.py)
  dir: null            # required there: writes <dir>/robot/<name>.xml (meshes in <name>_meshes/) and <dir>/robot/<name>.yaml
  name: null           # null: <robot.name>_file, so that `cmpx learn --config-dir <dir> robot=<name>` runs it
log:
  rate_hz: 100.0       # per-step MCAP logging rate (1000: every step)
  mcap: true           # write run.mcap
  scene: true          # and in it the robot for Foxglove's 3D panel: /tf (every body's pose) and /scene (its geoms)
  progress: true       # progress line on stderr when it is a terminal
bench:                 # `cmpx bench` (cmpx/commands/bench.py)
  sizes: [13, 52, 130] # batch sizes: the holes repeated (holes x seeds)
  steps: null          # steps per measured epoch (null: the task's whole epoch)
  naive_steps: 400     # steps of the per-simulation Python loop, for reference
  repeats: 5           # measurements per case; the fastest counts (other processes share the cores)
stability:             # `cmpx stability` (Section III-C, eqs 18-20)
  band_low: 0.1        # rad/s, the band Omega of eq 19
  band_high: 50.0      # rad/s
  axis: z              # axis of the 1-DOF loop: position x, y, z or rotation rx, ry, rz
  amplitude: 20.0      # N, chirp force at the tip that identifies P (x, y, z)
  # Nm, chirp torque about rx, ry, rz: the same static displacement relative
  # to the controller's stiffness, 20 N x kp_rot / kp_pos = 20 x 30 / 500
  amplitude_rot: 1.2
  chirp_duration: 12.0 # s
  chirp_f0: 0.05       # Hz
  chirp_f1: 12.0       # Hz
  bandwidth: 50.0      # rad/s, random signals: P validation, Q identification
collide:               # `cmpx collide`: an obstacle on one hole's approach (cmpx/tasks/collision.py)
  hole: 12             # index into task.holes: the far tip, the longest approach
  at: 0.7              # fraction of the approach where the peg meets the obstacle's near face
  thickness: 0.015     # m, along the approach direction
  width: 0.12          # m, across it
  above_path: 0.08     # m, top above the path there; the box stands on the table
  solref: [0.02, 1.0]  # its contact: time constant 20 ms, critically damped (soft-ish)
  solimp: [0.9, 0.95, 0.001, 0.5, 2.0]  # MuJoCo's dmin, dmax, width (m), midpoint, power
  friction: 0.3        # sliding friction of its contact
  max_epochs: 20       # learning the hole's TP without the obstacle (stops at e_c)
  stiff_kp_pos: [2500.0, 3000.0, 4000.0, 5000.0]  # N/m; the nearest free-motion error to the CMP's is compared
  impact_window: 0.05  # s after the first contact: the impact peak
render:                # `cmpx render`: one execution of a run as a video (cmpx/commands/render.py)
  run: null            # the run's directory (required): results/learn/<time>
  hole: 0              # index into the run's task.holes
  tool_mass: null      # kg, one of the run's task.tool_masses; null: the run's only tool mass
  duration: null       # s, the movement's total, one of the run's task.durations; null: the run's only duration
  epoch: last          # 1, 2, ... or last (that instance's last epoch in the run)
  format: mp4          # mp4 or gif
  fps: 25.0            # frames per second of the video, at the execution's own speed
  width: 640           # px
  height: 480          # px
  azimuth: 90.0        # deg, the free camera aimed between the start and the hole: 90 looks along +y (x right, z up)
  elevation: -10.0     # deg
  distance: 0.9        # m

hydra:
  run:
    dir: results/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: results/${hydra.job.name}/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  help:
    app_name: cmpx ${hydra.job.name}
    header: "cmpx ${hydra.job.name}: see README.md and `cmpx --help` for the commands."
