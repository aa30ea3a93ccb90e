# @package _global_
# The paper's experiment (Figs 4 and 5) on robosuite's KUKA LBR iiwa 14, read from its
# model file (robot=mjcf). An arm no one here wrote: robosuite 1.5.2's robot.xml and
# collision meshes, MIT, vendored in cmpx/sim/model_file/robosuite_iiwa/ with their licence.
# Its masses, inertias, joint limits, motors' torque limits (176, 176, 110, 110, 110,
# 40, 40 Nm) and joint damping (0.1 Nm s/rad) are the file's; it has no friction loss
# and no armature. The iiwa is larger than the LWR-4 (link 1 at 0.15 m, 0.42 m upper
# arm and forearm), so the paper's diamond of 13 holes (configs/task/peg_in_hole.yaml)
# is moved 0.10 m further out, and the start pose with it: there the iiwa reaches every
# hole with the peg down, every joint at least 27 deg inside its limits; at the
# paper's layout the near tip (0.45, 0) is out of reach at the insertion depth.
defaults:
  - override /robot: mjcf
seed: 0
robot:
  name: iiwa
  file: ${cmpx_root:cmpx/sim/model_file/robosuite_iiwa/robot.xml}
  # robosuite's right_hand (the default flange) is link 7 turned by pi about z, which
  # would put the peg-down orientation at joint 7 = +-pi, beyond its +-175 deg; the
  # tool hangs on link 7 itself, 44 mm up the flange's axis, at joint 7 ~ 0.
  flange: link_7
  # elbow up, as the LWR-4's posture (the iiwa's joints 2, 4, 6 turn the other way)
  posture: [0.0, 0.5, 0.0, -1.6, 0.0, 1.05, 0.0]
  # kg: the LBR iiwa 14 R820's rated payload (KUKA Roboter GmbH, LBR iiwa specification)
  rated_payload: 14.0
task:
  holes:               # configs/task/peg_in_hole.yaml's diamond, x + 0.10 m: centre (0.65, 0)
    - [0.55, 0.00]     #  0  near tip
    - [0.60, -0.05]    #  1
    - [0.60, 0.00]     #  2
    - [0.60, 0.05]     #  3
    - [0.65, -0.10]    #  4  right tip
    - [0.65, -0.05]    #  5
    - [0.65, 0.00]     #  6  centre
    - [0.65, 0.05]     #  7
    - [0.65, 0.10]     #  8  left tip
    - [0.70, -0.05]    #  9
    - [0.70, 0.00]     # 10
    - [0.70, 0.05]     # 11
    - [0.75, 0.00]     # 12  far tip
  start: [0.52, 0.0, 0.42]
learner:
  # The threshold on e_p (eq 21), calibrated for the iiwa once, on 2026-12-24, by
  # `python experiments/calibrate_e_c.py --out results/calibration -- experiment=iiwa`
  # (12 epochs of protocol (a), never stopping): e_c = 26.0450 gives 5.00 epochs on
  # average, as the paper's Fig. 5(a); any value in [24.2684, 27.8216) gives the same
  # counts. Frozen here.
  e_c: 26.05
