"""The simulator factory: a run's scene compiled once, and the lockstep batch of
any of its task instances, each at its own tool mass, with this seed's friction.

A run (:class:`cmpx.learner.Setup`) holds one :class:`Simulator`; the learner,
rl's rollouts and ``cmpx render`` ask it for a :class:`~cmpx.sim.batch.SceneBatch`
of the instances they execute. It is built from explicit sections (the robot,
the task's section, the task), never from a composed config.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import mujoco
import numpy as np

from cmpx.sim.batch import SceneBatch
from cmpx.sim.scene import compile_scene
from cmpx.sim.tool import TOOL_BODY

#: Stream id of the per-seed friction draw (sensor noise uses (seed, hole, epoch)).
FRICTION_STREAM = 0xF41C


@dataclass
class Simulator:
    """One compiled scene and what a batch of its simulations needs.

    Attributes
    ----------
    model : mujoco.MjModel
        The scene (arm, tool, the task's bodies), compiled with ``task``.
    robot : cmpx.config.RobotConf
        The arm's section.
    task : cmpx.config.TaskConf
        The task's section the scene was compiled from; its ``tool_mass`` [kg]
        is :attr:`compiled_mass`.
    task_model : cmpx.task_model.TaskModel
        The task: where its bodies go for an instance, and its depth site.
    friction : ndarray, shape (nv,)
        This seed's joint friction loss [Nm] (one robot per seed).
    nthread : int
        Threads of the batch (0: MuJoCo's choice).
    """

    model: mujoco.MjModel
    robot: Any
    task: Any
    task_model: Any
    friction: np.ndarray
    nthread: int = 0
    _inertia: dict = field(default_factory=dict, repr=False)  # tool inertia by mass

    @classmethod
    def compile(cls, robot, task, task_model, *, seed: int, friction_spread: float,
                nthread: int = 0) -> Simulator:
        """Compile the scene and draw this seed's joint friction.

        Parameters
        ----------
        robot : cmpx.config.RobotConf
        task : cmpx.config.TaskConf
            The task's section at the tool mass to compile with.
        task_model : cmpx.task_model.TaskModel
        seed : int
            The run's seed: the friction is drawn once from it, for all instances.
        friction_spread : float
            The relative spread of each joint's friction around the model's
            ``dof_frictionloss`` (``noise.friction_spread``), clipped at zero.
        nthread : int
        """
        model = compile_scene(robot, task, task_model=task_model)
        draw = np.random.default_rng([seed, FRICTION_STREAM]).standard_normal(model.nv)
        friction = model.dof_frictionloss * np.maximum(0.0, 1.0 + friction_spread * draw)
        return cls(model=model, robot=robot, task=task, task_model=task_model,
                   friction=friction, nthread=nthread)

    @property
    def compiled_mass(self) -> float:
        """The tool mass [kg] :attr:`model` was compiled with."""
        return float(self.task.tool_mass)

    def batch(self, positions: np.ndarray, tool_mass: np.ndarray) -> SceneBatch:
        """The simulations of B instances, in one batch.

        Parameters
        ----------
        positions : ndarray, shape (B, D)
            Each instance's position (the peg-in-hole's hole (x, y)) [m].
        tool_mass : ndarray, shape (B,)
            Each instance's tool mass [kg]; the compiled mass needs no change.
        """
        positions = np.asarray(positions, dtype=float)
        masses = np.asarray(tool_mass, dtype=float)
        same = np.all(masses == self.compiled_mass)
        scene = self.task_model.scene
        return SceneBatch(self.model, positions, nthread=self.nthread,
                          placement=scene.placement(self.model, positions),
                          depth_site=scene.depth_site_id(self.model),
                          frictionloss=np.broadcast_to(self.friction,
                                                       (len(positions), self.model.nv)),
                          tool_mass=None if same else masses,
                          tool_inertia=None if same else np.array(
                              [self.tool_inertia(m) for m in masses]))

    def tool_inertia(self, mass: float) -> np.ndarray:
        """The tool's principal inertia (3,) [kg m^2] at ``mass`` [kg], as the scene
        compiled at that mass has it (so a batch simulation matches that scene)."""
        if mass not in self._inertia:
            model = compile_scene(self.robot, replace(self.task, tool_mass=float(mass)),
                                  task_model=self.task_model)
            self._inertia[mass] = np.array(model.body_inertia[model.body(TOOL_BODY).id])
        return self._inertia[mass]
