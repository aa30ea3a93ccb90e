# KUKA LWR-4 (kinematics, masses and limits: README, "The robot model").
# The arm's own gravity is compensated (gravcomp), as by the KRC controller;
# joint friction, damping and the tool's weight are not.
name: lwr4
joint_damping: 0.5   # Nm s/rad
frictionloss: 0.5    # Nm
armature: 0.1        # kg m^2
gravcomp: true
timestep: 0.001      # s (1 kHz, as FRI)
