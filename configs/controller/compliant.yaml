# The paper's low-gain impedance control (eq 11): compliant, so it tracks badly
# alone; the torque primitive supplies the rest.
name: compliant
kp_pos: 500.0        # N/m, K_p for position
kp_rot: 30.0         # Nm/rad, K_p for orientation
damping_ratio: 1.0   # K_d: critical damping from the task-space inertia
ki: 0.0              # K_i, acceleration-error gain (kg)
kn: 1.0              # K_n, null-space damping (Nm s/rad)
