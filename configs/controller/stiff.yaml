# A stiff impedance controller for comparison (the LWR-4 allows up to 5000 N/m).
name: stiff
kp_pos: 2500.0       # N/m
kp_rot: 150.0        # Nm/rad
damping_ratio: 1.0
ki: 0.0
kn: 1.0
