"""cmpx: compliant movement primitives learned in MuJoCo.

A reproduction of Petric et al., "Accelerated Sensorimotor Learning of
Compliant Movement Primitives": a KUKA LWR-4 learns the torque primitives
(eqs 12-15) of a peg-in-hole task under low-gain impedance control (eq 11),
starting from zero or from statistical generalization of a database of
earlier primitives (eqs 22-23).

* :mod:`cmpx.primitives` -- DMPs and torque primitives (pure numpy).
* :mod:`cmpx.control` -- the impedance law of eq 11.
* :mod:`cmpx.sim` -- the MuJoCo models and the batched simulation.
* :mod:`cmpx.tasks` -- the peg-in-hole task and the obstacle.
* :mod:`cmpx.database` -- the database H and its generalization F.
* :mod:`cmpx.output` -- what a run writes.
* :mod:`cmpx.commands` -- the command-line commands.
"""
