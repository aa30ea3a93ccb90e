"""What a task provides to the learner, and how the learner finds it (``task.name``).

The learner and the 1 kHz loop know no task: a task is one module that
defines ``TASK``, a :class:`TaskModel` with

* its reference: the desired motion of each of its instances (an object with
  the attributes of :class:`cmpx.execution.DesiredMotion`, its orientation
  target included) and the position DMP that encodes it (whose weights are w_q
  of eq 22);
* its gains: eq 11's impedance gains from the config's ``controller`` section.

:func:`find_task` imports the module the config's ``task.name`` names, as
:func:`cmpx.sim.robots.robot_model` does for a robot: ``cmpx.tasks.<name>``, or
the name itself when it is a dotted module path (a task of one's own).  The
scene the task runs in is built by :mod:`cmpx.sim.scene` from the config's
``robot`` and ``task`` sections.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from cmpx.config import TaskConf

#: The package of the tasks that ship.
TASKS_PACKAGE = "cmpx.tasks"


@dataclass(frozen=True)
class TaskModel:
    """A task as the learner uses it.

    Attributes
    ----------
    name : str
        As in its config file (``task.name``).
    reference : callable
        ``reference(task, holes, dt, duration=None) -> (motion, dmp)``: from the
        config's ``task`` section, the hole centres (H, 2) [m] and the time step
        [s], the desired motion of the H holes over ``round(duration / dt) + 1``
        steps (``duration`` [s], None: the task's nominal one), each signal
        (H, T, 3), and the fitted :class:`cmpx.primitives.DMP` whose
        ``weights_`` (H, 3, N) are w_q of eq 22.
    gains : callable
        ``gains(controller) -> ImpedanceGains``: eq 11's gains from the config's
        ``controller`` section.
    """

    name: str
    reference: Callable
    gains: Callable


def find_task(task: TaskConf) -> TaskModel:
    """The :class:`TaskModel` of the module that ``task.name`` names.

    Parameters
    ----------
    task : TaskConf
        The config's ``task`` section.

    Returns
    -------
    TaskModel

    Raises
    ------
    ImportError
        No such module: neither ``cmpx.tasks.<name>`` nor, for a dotted name,
        the module itself.
    TypeError
        It defines no ``TASK`` of type :class:`TaskModel`.
    """
    name = task.name
    module_name = name if "." in name else f"{TASKS_PACKAGE}.{name}"
    module = importlib.import_module(module_name)
    found = getattr(module, "TASK", None)
    if not isinstance(found, TaskModel):
        raise TypeError(f"task.name: {module_name} defines no TASK (a "
                        "cmpx.task_model.TaskModel)")
    return found
