"""The tasks on the simulated arm: the paper's peg-in-hole, free-space reaching, an obstacle.

A task is one module defining ``TASK``, a :class:`cmpx.task_model.TaskModel`,
plus one config file ``configs/task/<name>.yaml`` (docs/extending.md):

* :mod:`cmpx.tasks.peg_in_hole` -- the peg-in-hole (``task=peg_in_hole``): its
  config section, one DMP of eqs 2-4 per hole, the hole block, its
  measurements and checks.
* :mod:`cmpx.tasks.reach` -- free-space reaching (``task=reach``): the tool,
  with its payload, to goals on a 3D grid or a list, and held there; no
  bodies, no contact.
* :mod:`cmpx.tasks.motion` -- what the tasks share: minimum-jerk
  demonstrations, one position DMP per instance and its rollout at any
  duration.
* :mod:`cmpx.tasks.torque_demand` -- whether a task's movement at a given
  duration is within the motors' torque limits (inverse dynamics).
* :mod:`cmpx.tasks.collision` -- an unforeseen obstacle on the approach path
  and the forces on it (``cmpx collide``).
"""
