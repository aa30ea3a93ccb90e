"""The tasks on the simulated arm: the paper's peg-in-hole, the obstacle of ``cmpx collide``.

* :mod:`cmpx.tasks.peg_in_hole` -- the peg-in-hole kinematics (one DMP of
  eqs 2-4 per hole) and its scene from a config.
* :mod:`cmpx.tasks.collision` -- an unforeseen obstacle on the approach path
  and the forces on it (``cmpx collide``).
"""
