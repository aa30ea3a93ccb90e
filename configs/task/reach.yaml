# @package _global_
# Free-space reaching: the tool, with its payload, moves from the start pose to
# each goal (minimum jerk) and holds it there, tool down throughout; no hole,
# no table, no contact. name chooses the task: cmpx/tasks/reach.py, whose
# ReachConf is the schema of these keys.
# This file sets task (below) and learner.e_c (the task's own threshold): it
# is written at the global package so that it can hold both.
task:
  name: reach
  # The goals, [x, y, z] in m in the robot base frame, e.g. [[0.5, 0.0, 0.3], ...];
  # null: the points of grid (x slowest, then y, then z).
  goals: null
  # A box the LWR-4 reaches everywhere with the tool down (the task's check,
  # cmpx.tasks.reach.unreachable): 3 x 4 x 3 = 36 goals, 20 cm in x, 30 cm in
  # y, 20 cm in z, 10 cm apart. The Panda reaches the same box (robot=panda:
  # every goal passes its check too), so both arms share it.
  grid:
    min: [0.45, -0.15, 0.22]
    max: [0.65, 0.15, 0.42]
    counts: [3, 4, 3]
  only: null             # indices into the goals to run; null: all
  # Protocol (c)'s learning order: null or spanning (cmpx.order.spanning_order),
  # uncertainty, random, or a list of goal indices.
  order: null
  start: [0.42, 0.0, 0.42]  # m, the tool tip at the start of every epoch (tool down; the arm's pose by IK)
  peg_size: 0.02         # m, side of the tool's square peg (its shape; it touches nothing)
  tool_mass: 1.5         # kg, not gravity-compensated: its weight is what the TPs learn
  tool_masses: null      # kg each; null: the one mass tool_mass (the query (x, y, z))
  t_move: 2.0            # s, minimum-jerk move from the start to the goal
  t_hold: 0.5            # s, hold at the goal
  durations: null        # s each (the total of move and hold); null: the nominal 2.5 s
  dmp:                   # the Cartesian position DMP of each goal's path (eqs 2-6)
    n_kernels: 25
    alpha_z: 48.0
    beta_z: 12.0         # alpha_z / 4: critical damping
    alpha_s: 2.0         # eq 6; shared by the DMP and the torque primitive
learner:
  # Threshold on e_p (eq 21, m summed over the 2501 steps of the nominal 2.5 s:
  # a mean error of 6.69 mm). Calibrated once, 2026-12-24, by
  # `python experiments/calibrate_e_c.py --out <a folder> -- task=reach`
  # (the peg-in-hole's rule: the value at which protocol (a) needs 5.00 epochs
  # on average over the 36 goals at these defaults, seed 0); any value in
  # [16.7306, 16.7556) gives the same counts. Frozen here, not recomputed.
  e_c: 16.7431
