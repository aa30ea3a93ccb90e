"""What a task provides to the learner, the loop, the scene and the tables, and how they find it.

A task is one module that defines ``TASK``, a :class:`TaskModel`, plus one
config file ``configs/task/<file>.yaml`` whose ``name`` names it (the
``task`` group's files are the tasks, :data:`cmpx.registry.TASKS`). In the
manner of dm_control, the physics is built from explicit arguments and the
task hands over what differs from task to task:

* its **config section**: a dataclass, a subclass of
  :class:`cmpx.config.TaskConf` (the keys every task shares, and its own);
  the section's ``positions`` are its **instances** (a hole's (x, y), a
  goal's (x, y, z)) and their ``position_names`` the **query parameters**
  of eq 23 (the tables' coordinate columns);
* the **reference** of each instance: its desired motion (a
  :class:`cmpx.execution.DesiredMotion`) and the position DMP that encodes
  it (whose weights are w_q of eq 22), and the demonstration it is fitted to;
* the **orientation target** the tip is held at (eq 11);
* the **bodies it adds to the scene** (:class:`TaskScene`), and how each
  simulation of a batch places them at its instance;
* what it **measures** besides e_p (eq 21): its own columns of
  ``epochs.csv``, from what the loop recorded (:class:`cmpx.execution.Execution`);
* the **check** of its instances on the model (reach, collisions at the
  start): bad input before a run starts.

:func:`find_task` and :func:`load_task` find a task by ``task.name``: the
name of a module of :mod:`cmpx.tasks` that ships, or the ``module:attribute``
of a :class:`TaskModel` of one's own (a module on ``PYTHONPATH``), as
``database.generalizer`` names a generalizer of one's own.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from cmpx.control import ImpedanceGains
from cmpx.errors import ConfigError
from cmpx.registry import TASKS, load_target

#: The package of the tasks that ship.
TASKS_PACKAGE = "cmpx.tasks"
#: What a task module's ``TASK`` is.
TASK_KIND = "cmpx.task_model:TaskModel"


def impedance_gains(controller) -> ImpedanceGains:
    """The gains of eq 11 from the config's ``controller`` section.

    Parameters
    ----------
    controller : ControllerConf

    Returns
    -------
    ImpedanceGains
    """
    return ImpedanceGains(kp_pos=controller.kp_pos, kp_rot=controller.kp_rot,
                          damping_ratio=controller.damping_ratio, ki=controller.ki,
                          kn=controller.kn)


def no_bodies(spec: mujoco.MjSpec, task, at=None) -> None:
    """A task that adds nothing to the scene (:attr:`TaskScene.add`)."""


def no_table(task) -> None:
    """A scene without a table (:attr:`TaskScene.table_z`)."""
    return None


@dataclass(frozen=True)
class TaskScene:
    """What a task adds to the scene, and how a batch places it per simulation.

    One compiled model serves every instance of the task: what differs from
    instance to instance is one static body (no joints), which each
    simulation of a ``mujoco.batch.Batch`` moves to its own instance by its
    row of ``body_pos``.

    Attributes
    ----------
    add : callable
        ``add(spec, task, at=None)``: the task's bodies added to the
        ``mujoco.MjSpec`` after the arm and the tool, at instance position
        ``at`` ((D,) [m]; None: where the task puts them by default).
    table_z : callable
        ``table_z(task) -> float or None``: the height of the table top in
        front of the robot [m], or None for no table.
    placed_body : str, optional
        The body moved to each simulation's instance; None: nothing moves.
    place : callable, optional
        ``place(model, positions) -> ndarray (B, 3)``: ``placed_body``'s
        ``body_pos`` rows [m] for B instance positions (B, D) [m].
    depth_site : str, optional
        The site the loop measures the tip's depth below [m] (the hole's top
        for peg-in-hole); None: the depth is not measured (zero).
    """

    add: Callable = no_bodies
    table_z: Callable = no_table
    placed_body: str | None = None
    place: Callable | None = None
    depth_site: str | None = None

    def placement(self, model: mujoco.MjModel, positions) -> dict[int, np.ndarray]:
        """The ``body_pos`` rows that put B simulations at their instances.

        Parameters
        ----------
        model : mujoco.MjModel
            The compiled scene.
        positions : array_like, shape (B, D)
            The instances' positions [m].

        Returns
        -------
        dict of int to ndarray (B, 3)
            Body id -> its rows [m]; empty when the task places nothing.
        """
        if self.placed_body is None or self.place is None:
            return {}
        rows = self.place(model, np.atleast_2d(np.asarray(positions, dtype=float)))
        return {model.body(self.placed_body).id: np.asarray(rows, dtype=float)}

    def depth_site_id(self, model: mujoco.MjModel) -> int:
        """The id of :attr:`depth_site` in ``model``, or -1 when the task has none."""
        return -1 if self.depth_site is None else model.site(self.depth_site).id


def no_measures(execution) -> dict[str, np.ndarray]:
    """A task without columns of its own (:attr:`TaskModel.measure`)."""
    return {}


@dataclass(frozen=True)
class TaskModel:
    """A task as the learner, the loop, the scene and the tables use it.

    Attributes
    ----------
    name : str
        The task's name (the database's metadata ``task``).
    conf : type
        The dataclass of its config section, a subclass of
        :class:`cmpx.config.TaskConf`; ``task.name`` chooses it when a config
        is composed.
    reference : callable
        ``reference(task, positions, dt, duration=None) -> (motion, dmp)``:
        from the config's ``task`` section, the instances' positions (H, D)
        [m] and the time step [s], the desired motion of the H instances over
        ``round(duration / dt) + 1`` steps (``duration`` [s], None: the task's
        nominal one), each signal (H, T, 3), with the orientation target
        ``R_d``; and the fitted :class:`cmpx.primitives.DMP` whose
        ``weights_`` (H, 3, N) are w_q of eq 22.
    orientation : callable
        ``orientation(task) -> ndarray (3, 3)``: the tip's orientation target,
        held throughout (the start pose's too).
    scene : TaskScene
        The bodies it adds to the scene.
    demonstration : callable, optional
        ``demonstration(task, positions, dt) -> (t (T,), y (H, T, 3))``: the
        demonstrated tip paths the DMPs are fitted to, at the nominal
        duration (the torque-limit check of ``task.durations`` follows them,
        :mod:`cmpx.tasks.torque_demand`); None: no such check.
    columns : tuple of str
        Its own columns of ``epochs.csv``, after ``max_error_mm``.
    measure : callable
        ``measure(execution) -> {column: ndarray (B,)}``: those columns' values
        for each simulation of a :class:`cmpx.execution.Execution`.
    unreachable : callable, optional
        ``unreachable(robot, task, model=None) -> [(k, reason), ...]``: the
        selected instances (index into ``task.positions``) the arm cannot work
        at, and why; ``model`` the compiled scene (default compiled there).
        None: no check.
    gains : callable
        ``gains(controller) -> ImpedanceGains``: eq 11's gains from the
        config's ``controller`` section (default :func:`impedance_gains`).
    """

    name: str
    conf: type
    reference: Callable
    orientation: Callable
    scene: TaskScene = TaskScene()
    demonstration: Callable | None = None
    columns: tuple[str, ...] = ()
    measure: Callable = no_measures
    unreachable: Callable | None = None
    gains: Callable = impedance_gains

    def measures(self, execution) -> dict[str, np.ndarray]:
        """:attr:`measure` of an execution, checked to give exactly :attr:`columns`.

        Raises
        ------
        ValueError
            It gave other columns than the task declares.
        """
        found = self.measure(execution)
        if tuple(found) != tuple(self.columns):
            raise ValueError(f"task {self.name}: measure gave the columns {list(found)}, "
                             f"its columns are {list(self.columns)}")
        return found

    def quaternion(self, task) -> np.ndarray:
        """:attr:`orientation` as a unit quaternion (w, x, y, z), as the inverse
        kinematics of the start pose takes it."""
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.asarray(self.orientation(task), dtype=float).ravel())
        return quat


def load_task(name: str) -> TaskModel:
    """The :class:`TaskModel` that a ``task.name`` names.

    Parameters
    ----------
    name : str
        A task that ships (the module ``cmpx.tasks.<name>``, whose ``TASK``
        it is), or ``"module:attribute"`` of a task of one's own.

    Returns
    -------
    TaskModel

    Raises
    ------
    ConfigError
        Under ``task.name``: an unknown name (the message lists the tasks
        that ship), or a ``module:attribute`` that is not found, fails to
        import or is not a :class:`TaskModel`.
    """
    if isinstance(name, str) and ":" in name:
        return load_target("task.name", name, TASK_KIND)
    module = f"{TASKS_PACKAGE}.{name}"
    if not isinstance(name, str) or not name.isidentifier() or \
            importlib.util.find_spec(module) is None:
        raise ConfigError("task.name", f"unknown task {name!r}, valid: "
                          f"{', '.join(repr(n) for n in TASKS.names())} "
                          "or a module:attribute of your own")
    return load_target("task.name", f"{module}:TASK", TASK_KIND)


def find_task(task) -> TaskModel:
    """The :class:`TaskModel` of a config's ``task`` section (:func:`load_task` of
    its ``name``).

    Parameters
    ----------
    task : TaskConf
        The config's ``task`` section.

    Returns
    -------
    TaskModel
    """
    return load_task(task.name)
