# A stiff impedance controller for comparison (the LWR-4 allows up to 5000 N/m).
name: stiff
kp_pos: 2500.0       # N/m, K_p for position
kp_rot: 150.0        # Nm/rad, K_p for orientation
damping_ratio: 1.0   # K_d: critical damping from the task-space inertia
ki: 0.0              # K_i, acceleration-error gain (kg)
kn: 1.0              # K_n, null-space damping (Nm s/rad)
