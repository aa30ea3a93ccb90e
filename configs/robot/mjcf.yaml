# An arm from a model file another project wrote: robot=mjcf robot.file=<arm.xml | arm.urdf>
# (cmpx/sim/model_file, docs/adding-a-robot.md). Every null below defaults from the file.
name: mjcf
module: cmpx.sim.model_file  # reads robot.file: any name
file: ???              # the MJCF .xml or URDF .urdf (meshes relative to it, or package://)
flange: null           # the body or site the tool attaches to; null: the joint-less child of the last arm link, else that link
joints: null           # the arm's joints, base to flange; null: the hinges from the base to the flange (>= 6)
torque_limits: null    # Nm per joint; null: the file's motor ctrlrange x gear, else forcerange, else the URDF effort
posture: null          # rad per joint, the IK's null-space posture; null: the keyframe 'home' (else the first), else mid-range
rated_payload: null    # kg, the most a tool may weigh; null: the file's <numeric name="rated_payload">
joint_damping: null    # Nm s/rad on every joint; null: the file's per joint
frictionloss: null     # Nm on every joint; null: the file's per joint (spread per seed: noise.friction_spread)
armature: null         # kg m^2 on every joint; null: the file's per joint
gravcomp: true         # the links' gravity compensated (the tool's is not)
timestep: 0.001        # s
