# Peg-in-hole at the paper's 13 hole positions: a diamond on a 5 cm grid, the
# points (i, j) with |i| + |j| <= 2, centred at (0.55, 0) m in the robot base
# frame, all with their tops on the plane z = hole_top_z.
# name chooses the task: cmpx/tasks/peg_in_hole.py, whose PegInHoleConf is the
# schema of these keys (a task of one's own: module:attribute, docs/extending.md).
name: peg_in_hole
holes:                 # [x, y] in m; index: position in the diamond
  - [0.45, 0.00]       #  0  near tip
  - [0.50, -0.05]      #  1
  - [0.50, 0.00]       #  2
  - [0.50, 0.05]       #  3
  - [0.55, -0.10]      #  4  right tip
  - [0.55, -0.05]      #  5
  - [0.55, 0.00]       #  6  centre
  - [0.55, 0.05]       #  7
  - [0.55, 0.10]       #  8  left tip
  - [0.60, -0.05]      #  9
  - [0.60, 0.00]       # 10
  - [0.60, 0.05]       # 11
  - [0.65, 0.00]       # 12  far tip
only: null             # indices to run; null: all
# Protocol (c)'s learning order; null: holes that span the layout first
# (cmpx.order.spanning_order: the extremes in x and y, then farthest-point),
# so that every later hole is interpolated, as in the paper's Fig. 4(c). For
# these 13 holes: [0, 8, 12, 4, 6, 1, 3, 9, 11, 2, 5, 7, 10] -- the four tips,
# the centre, the four off-axis corners, the four inner neighbours.
# spanning: the same; random: a permutation drawn from the seed; uncertainty:
# next, the hole (of those left, at any tool mass) with the largest GP
# predictive standard deviation given the database so far (the spanning order
# breaks ties, e.g. the first hole); or a list of hole indices.
order: null
hole_top_z: 0.22       # m, top of the hole block in the base frame (the table at hole_top_z - hole_depth)
start: [0.42, 0.0, 0.42]  # m, the peg tip at the start of every epoch (peg down; the arm's pose by IK)
approach_height: 0.03  # m above the hole top at the end of the approach
insertion_depth: 0.035 # m below the hole top at the end of the insertion
hole_depth: 0.04       # m, the table surface to the block's top
clearance: 0.0005      # m per side between peg and hole
chamfer: 0.002         # m, width (= height) of the 45 deg chamfer on the hole's edges
peg_size: 0.02         # m, side of the square peg
tool_mass: 1.5         # kg, not gravity-compensated: its weight is what the TPs learn
# The tool masses of the task's instances, in kg (each > 0): every hole is
# learned once per mass, all in one batch, and the database's query becomes
# (x, y, tool_mass). null: the one mass tool_mass, the query (x, y).
tool_masses: null
t_approach: 2.0        # s, minimum-jerk approach to above the hole
t_insert: 1.5          # s, straight vertical insertion
t_hold: 0.5            # s, hold at depth
# The movement durations of the task's instances, in s (each > 0): the total of
# approach, insertion and hold, all three scaled together (the DMP's time
# constant tau of eqs 2-6, and with it the torque primitive's phase). Every
# hole is learned once per duration (and tool mass), all in one run, and the
# database's query gains `duration`. e_c is scaled by each execution's steps
# over the nominal one's (docs/generalization.md). null: the nominal
# t_approach + t_insert + t_hold (4.0 s), the query without duration.
durations: null
dmp:                   # the Cartesian position DMP of each hole's path (eqs 2-6)
  n_kernels: 25
  alpha_z: 48.0
  beta_z: 12.0         # alpha_z / 4: critical damping
  alpha_s: 2.0         # eq 6; shared by the DMP and the torque primitive
