"""Tasks that use the simulation: the peg-in-hole kinematics and its scene from a config."""
