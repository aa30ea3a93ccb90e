# KUKA LWR-4 (kinematics, masses and limits: cmpx/sim/lwr4.py, with its sources).
# The arm's own gravity is compensated (gravcomp), as by the KRC controller;
# joint friction, damping and the tool's weight are not.
name: lwr4
module: cmpx.sim.lwr4  # defines ROBOT, the model function and limits (docs/adding-a-robot.md)
# kg, the most a tool may weigh (task.tool_mass, task.tool_masses): the
# KUKA LWR 4+'s rated payload, 7 kg (KUKA Roboter GmbH, LWR 4+ specification;
# reference [3] of cmpx/sim/lwr4.py)
rated_payload: 7.0
joint_damping: 0.5   # Nm s/rad, viscous, every joint
frictionloss: 0.5    # Nm, Coulomb friction, every joint (spread per seed: noise.friction_spread)
armature: 0.1        # kg m^2, reflected rotor inertia, every joint
gravcomp: true       # the links' gravity compensated (the tool's is not)
timestep: 0.001      # s (1 kHz, as FRI)
