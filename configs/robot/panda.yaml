# Franka Emika Panda (kinematics, limits and the identified masses, centres of
# mass and inertias of Gaz et al., RA-L 2019: cmpx/sim/panda.py, with its sources).
# The arm's own gravity is compensated (gravcomp), as by Franka's controller;
# joint friction and the tool's weight are not.
name: panda
module: cmpx.sim.panda  # defines ROBOT, the model function and limits (docs/adding-a-robot.md)
# kg, the most a tool may weigh (task.tool_mass, task.tool_masses): the
# Franka Emika Panda's rated payload, 3 kg (Franka Emika GmbH, Panda datasheet,
# technical data; reference [3] of cmpx/sim/panda.py)
rated_payload: 3.0
joint_damping: 0.0   # Nm s/rad: the published friction model has no viscous term
frictionloss: null   # Nm; null: per joint, the Coulomb level phi_1/2 of the published sigmoid (cmpx/sim/panda.py)
armature: 0.0        # kg m^2: the identified model is link-side (from the joint torque sensors), rotors not included
gravcomp: true       # the links' gravity compensated (the tool's is not)
timestep: 0.001      # s (1 kHz, as the Franka Control Interface)
