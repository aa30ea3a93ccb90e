"""The typed schema of the configuration, section by section: the arm, its
controller, the learner, the database, the task, the noise, and the whole.

Every field is typed and has no default (omegaconf's ``MISSING``): the values
are in ``configs/``. Each section's ``check`` tests the ranges no type
expresses and names the offending key; the checks across sections are
:func:`cmpx.config.validate.validate`'s. The sections only some commands read
(log, render, collide, stability, bench, rl) are in
:mod:`cmpx.config.sections`. The task's section is the one class not here:
:class:`TaskConf` holds what every task's section has, and each task's module
declares its own dataclass, which ``task.name`` chooses (:func:`task_section`).
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

from omegaconf import MISSING, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from cmpx.config.ranges import check_indices, distinct_positive, non_negative, positive
from cmpx.config.sections import (
    BenchConf,
    CollideConf,
    LogConf,
    RenderConf,
    RlConf,
    StabilityConf,
)
from cmpx.errors import ConfigError
from cmpx.registry import GENERALIZERS, ROBOTS

#: The implementations of the 1 kHz loop (cmpx.execution.execute's ``engine``).
ENGINES = ("auto", "native", "numpy")

#: The learning-order policies of protocol (c) besides an explicit list (task.order).
ORDER_POLICIES = ("spanning", "uncertainty", "random")


@dataclass
class RobotConf:
    """The arm (``configs/robot/``): the module that builds it, its rated
    payload [kg] (the most a tool may weigh), its joints' damping, friction and
    armature, which with the tool the torque primitives learn; the arm's own
    gravity is compensated (gravcomp), as the robot's own controller does
    (cmpx/sim/robots.py, docs/adding-a-robot.md).

    ``robot=mjcf`` reads the arm from a model file, ``file`` (an MJCF ``.xml``
    or a URDF ``.urdf``; :mod:`cmpx.sim.model_file`). Its ``flange``,
    ``joints``, ``torque_limits`` and ``posture`` (and ``rated_payload``,
    ``joint_damping``, ``frictionloss`` and ``armature`` when null) default
    from the file. The file keys have a default (null) in the schema, unlike
    every other key, so that the built-in arms' and users' own robot files need
    not name keys that only a model file reads."""

    name: str = MISSING
    module: str = MISSING
    rated_payload: float | None = MISSING
    joint_damping: float | None = MISSING
    frictionloss: float | None = MISSING
    armature: float | None = MISSING
    gravcomp: bool = MISSING
    timestep: float = MISSING
    file: str | None = MISSING
    flange: str | None = MISSING
    joints: list[str] | None = MISSING
    torque_limits: list[float] | None = MISSING
    posture: list[float] | None = MISSING

    #: The keys only an arm from a model file reads.
    FILE_KEYS = ("file", "flange", "joints", "torque_limits", "posture")

    def check(self, prefix: str) -> None:
        """Raise :class:`ConfigError` for a value out of range; ``prefix`` is
        the section's key with its dot (``"robot."``).

        ``name`` must be the name the module's ``ROBOT`` declares
        (:class:`cmpx.sim.robots.RobotModel`), so that a run is labelled with
        the arm it simulates. The module is imported (with MuJoCo, ~0.1 s;
        :meth:`cmpx.registry.ConfigGroup.declared`); no model is built, except
        for an arm from a model file: the file is read and the arm compiled
        alone (a few ms, ~0.1 s with meshes; cached), so that a file it cannot
        use is bad input here, and a null ``rated_payload`` is set to the
        file's.
        """
        positive(prefix, self, "timestep")
        declared = ROBOTS.declared(f"{prefix}module", self.module)
        if declared.from_conf is not None:
            self._check_file_robot(prefix, declared)
        else:
            if self.name != declared.name:
                raise ConfigError(f"{prefix}name", f"must be '{declared.name}', the name "
                                  f"{self.module}.ROBOT declares, got '{self.name}'")
            for name in self.FILE_KEYS:
                if getattr(self, name) is not None:
                    raise ConfigError(f"{prefix}{name}", f"only an arm from a model file "
                                      f"(robot=mjcf) reads it; {self.name} is built by "
                                      f"{self.module}")
            for name in ("rated_payload", "joint_damping", "armature"):
                if getattr(self, name) is None:
                    raise ConfigError(f"{prefix}{name}", f"null takes a model file's value "
                                      f"(robot=mjcf); {self.name} has none: give a value")
        positive(prefix, self, "rated_payload")
        for name in ("joint_damping", "armature", "frictionloss"):
            if getattr(self, name) is not None:
                non_negative(prefix, self, name)

    def _check_file_robot(self, prefix: str, declared: Any) -> None:
        """The model file read and its arm checked; ``rated_payload`` resolved."""
        if self.file is None:
            raise ConfigError(f"{prefix}file", f"robot.module {self.module} reads the arm "
                              "from a model file: give robot.file=<arm.xml | arm.urdf>")
        model = declared.from_conf(self)  # ConfigError naming the key, one line
        if self.rated_payload is None:
            if model.rated_payload is None:
                raise ConfigError(f"{prefix}rated_payload", f"{self.file} states no rated "
                                  "payload (a <numeric name=\"rated_payload\">): give it in kg")
            self.rated_payload = float(model.rated_payload)


@dataclass
class ControllerConf:
    """Gains of the impedance law, eq 11 (``configs/controller/``)."""

    name: str = MISSING
    kp_pos: float = MISSING
    kp_rot: float = MISSING
    damping_ratio: float = MISSING
    ki: float = MISSING
    kn: float = MISSING

    def check(self, prefix: str) -> None:
        """Raise :class:`ConfigError` for a value out of range."""
        for name in ("kp_pos", "kp_rot", "damping_ratio"):
            positive(prefix, self, name)
        for name in ("ki", "kn"):
            non_negative(prefix, self, name)


@dataclass
class LearnerConf:
    """The torque-primitive learner, eqs 12-15, and its stop rule, eq 21
    (``configs/learner/``)."""

    n_kernels: int = MISSING
    forgetting: float = MISSING
    alpha_t: float = MISSING
    beta_t: float = MISSING
    alpha_r: float = MISSING
    beta_r: float = MISSING
    kernel_width: float | None = MISSING
    e_c: float = MISSING
    max_epochs: int = MISSING
    stop_at_e_c: bool = MISSING
    reset_covariance: bool = MISSING
    max_covariance: float | None = MISSING
    q_filter_cutoff: float | None = MISSING
    q_filter_order: int = MISSING

    def check(self, prefix: str) -> None:
        """Raise :class:`ConfigError` for a value out of range."""
        if self.q_filter_cutoff is not None:
            positive(prefix, self, "q_filter_cutoff")
        if self.q_filter_order < 1:
            raise ConfigError(f"{prefix}q_filter_order",
                              f"must be >= 1, got {self.q_filter_order}")
        if self.n_kernels < 2:
            raise ConfigError(f"{prefix}n_kernels", f"must be >= 2, got {self.n_kernels}")
        if not (0.0 < self.forgetting <= 1.0):
            raise ConfigError(f"{prefix}forgetting", f"must be in (0, 1], got {self.forgetting}")
        for name in ("alpha_t", "e_c"):
            positive(prefix, self, name)
        for name in ("beta_t", "alpha_r", "beta_r"):
            non_negative(prefix, self, name)
        if self.kernel_width is not None:
            positive(prefix, self, "kernel_width")
        if self.max_epochs < 1:
            raise ConfigError(f"{prefix}max_epochs", f"must be >= 1, got {self.max_epochs}")
        if self.max_covariance is not None:
            positive(prefix, self, "max_covariance")

    def check_sampling(self, prefix: str, timestep: float, durations: Sequence[float]) -> None:
        """Raise :class:`ConfigError` for a Q-filter cutoff the epoch's record
        cannot realise: at or above the Nyquist frequency ``pi / timestep``, or
        below ``2 pi / T`` for the shortest movement ``T`` [s].

        The filter (:func:`cmpx.qfilter.zero_phase_lowpass`) runs a Butterworth
        forwards and backwards over the epoch's ``T / timestep + 1`` steps, each
        end padded by its odd reflection over the whole record (``padlen`` =
        steps - 1, T seconds), the filter started in the steady state of the
        first sample (scipy's ``sosfilt_zi``). Below ``2 pi / T`` the record
        holds no frequency under the cutoff but its mean, and the filter's
        transient (a few ``1 / cutoff``) outlasts the padding: the TP's end
        values and slopes are lost. Measured at 1 kHz, order 2, on a ramp (which
        the filter should pass), the largest error relative to the ramp, the
        same for T = 2, 4 and 30 s: 0.06-0.07 % at ``cutoff T = 2 pi``,
        1.8-2.0 % at 4, 3.6-4.1 % at 2, 53-60 % at 1.

        Where the filter fails outright ("Singular matrix") is far below: each
        second-order section's denominator sums to
        ``a(1) ~ (cutoff timestep)^2``, which rounds to 0 once it is under
        half an ulp of 1, ``(cutoff timestep)^2 < eps / 2``, and
        ``sosfilt_zi``'s solve of ``(I - A) zi = B`` fails with "Singular
        matrix": below ``sqrt(eps / 2) / timestep = 1.05e-5 rad/s`` at 1 kHz
        (bisected: 1.0537e-5 rad/s for the default 4 s at order 2). With
        ``T`` at most
        :data:`cmpx.config.validate.MAX_EXECUTION_STEPS` steps, ``2 pi / T >=
        2 pi / MAX_EXECUTION_STEPS / timestep``, ~2e4 times that, so the
        record bound implies it.

        Parameters
        ----------
        prefix : str
            ``"learner."``.
        timestep : float
            ``robot.timestep`` [s].
        durations : sequence of float
            Every instance's movement duration [s] (``task.duration_list``).
        """
        if self.q_filter_cutoff is None:
            return
        key, cutoff = f"{prefix}q_filter_cutoff", self.q_filter_cutoff
        nyquist = math.pi / timestep
        if cutoff >= nyquist:
            raise ConfigError(key, f"must be below the Nyquist frequency {nyquist:.6g} rad/s "
                              f"(robot.timestep {timestep:g} s), got {cutoff}")
        shortest = min(durations)
        lowest = 2.0 * math.pi / shortest
        if cutoff < lowest:
            raise ConfigError(key, f"must be >= 2 pi / T = {lowest:.4g} rad/s for the shortest "
                              f"movement, T = {shortest:g} s (task.durations or t_approach + "
                              f"t_insert + t_hold): a lower cutoff's transient outlasts the "
                              f"epoch's record, got {cutoff}")


@dataclass
class DatabaseConf:
    """The database H of eq 22 and its generalizer F of eq 23 (``configs/database/``)."""

    path: str | None = MISSING
    # The robot a database without a robot record (written before databases had
    # one) was learned on, as the seeding option that names it knows.
    learned_on: str | None = MISSING
    generalizer: str = MISSING
    lwr_bandwidth: float = MISSING
    gpr_restarts: int = MISSING

    def check(self, prefix: str) -> None:
        """Raise :class:`ConfigError` for a value out of range, or a generalizer
        :data:`cmpx.registry.GENERALIZERS` does not find."""
        GENERALIZERS.check(self.generalizer)  # a generalizer of your own: imported
        positive(prefix, self, "lwr_bandwidth")
        if self.gpr_restarts < 0:
            raise ConfigError(f"{prefix}gpr_restarts", f"must be >= 0, got {self.gpr_restarts}")


@dataclass
class DmpConf:
    """The Cartesian position DMP, eqs 2-6 (``task.dmp``)."""

    n_kernels: int = MISSING
    alpha_z: float = MISSING
    beta_z: float = MISSING
    alpha_s: float = MISSING

    def check(self, prefix: str) -> None:
        """Raise :class:`ConfigError` for a value out of range."""
        if self.n_kernels < 2:
            raise ConfigError(f"{prefix}n_kernels", f"must be >= 2, got {self.n_kernels}")
        for name in ("alpha_z", "beta_z", "alpha_s"):
            positive(prefix, self, name)


class TaskConf:
    """The config's ``task`` section: what every task's section has.

    Each task declares its own section, a dataclass subclassing this one (in
    its module, :attr:`cmpx.task_model.TaskModel.conf`; the peg-in-hole's is
    :class:`cmpx.tasks.peg_in_hole.PegInHoleConf`), and ``task.name`` chooses
    it when a config is composed (:func:`task_section`). Every section has
    the keys below, which the learner, the protocols, the scene and the
    checks read, and its own besides. A subclass says where its instances
    are (:attr:`positions_key`, :attr:`position_names`) and which keys make
    up its demonstrated movement (:attr:`phase_keys`), and checks its ranges
    (:meth:`check`, with the helpers here).

    Attributes
    ----------
    name : str
        The task (:func:`cmpx.task_model.load_task`): one that ships, or
        ``module:attribute`` of one's own.
    only : list of int or None
        The instances to run (indices into :attr:`positions`); None: all.
    order : str, list of int or None
        Protocol (c)'s learning order: :data:`ORDER_POLICIES`, a list of
        indices, or None (spanning).
    start : list of float
        The tip's start pose [m], (x, y, z) in the base frame.
    peg_size : float
        [m], the side of the tool's square peg.
    tool_mass : float
        [kg], not gravity-compensated.
    tool_masses : list of float or None
        The tool masses of the task's instances [kg]; None: ``[tool_mass]``.
    durations : list of float or None
        The movement durations of the task's instances [s]; None: the
        nominal one.
    dmp : DmpConf
        The Cartesian position DMP of each instance (eqs 2-6).
    """

    name: str
    only: list[int] | None
    order: Any
    start: list[float]
    peg_size: float
    tool_mass: float
    tool_masses: list[float] | None
    durations: list[float] | None
    dmp: DmpConf

    #: The key of the instances' positions, e.g. ``"holes"`` (errors name it).
    positions_key: ClassVar[str] = "positions"
    #: The query parameters of eq 23 a position holds, e.g. ``("x", "y")`` [m].
    position_names: ClassVar[tuple[str, ...]] = ("x", "y", "z")
    #: What an instance is called in messages, e.g. ``"hole"``.
    instance_noun: ClassVar[str] = "instance"
    #: The keys of the demonstrated movement's phases [s], whose sum is its duration.
    phase_keys: ClassVar[tuple[str, ...]] = ()

    @property
    def positions(self) -> list[list[float]]:
        """The instances' positions (H, D) [m], D = ``len(position_names)``."""
        return getattr(self, self.positions_key)

    @property
    def masses(self) -> list[float]:
        """The tool masses of the task's instances [kg]: ``tool_masses``, or
        ``[tool_mass]`` when it is null."""
        return [float(m) for m in self.tool_masses] if self.tool_masses is not None \
            else [float(self.tool_mass)]

    @property
    def phases(self) -> dict[str, float]:
        """The demonstrated movement's phases [s], key -> duration."""
        return {key: getattr(self, key) for key in self.phase_keys}

    @property
    def nominal_duration(self) -> float:
        """The demonstrated movement's total [s], the sum of its :attr:`phases`."""
        return float(sum(self.phases.values()))

    @property
    def duration_list(self) -> list[float]:
        """The movement durations of the task's instances [s]: ``durations``, or
        the nominal one (:attr:`nominal_duration`) when it is null."""
        return [float(d) for d in self.durations] if self.durations is not None \
            else [self.nominal_duration]

    def check(self, prefix: str) -> None:
        """Raise :class:`ConfigError` for a value out of range (a subclass's own)."""
        raise NotImplementedError(f"{type(self).__name__} checks nothing")

    def check_positions(self, prefix: str) -> None:
        """:attr:`positions` not empty, each a finite point of :attr:`position_names`."""
        key, form = f"{prefix}{self.positions_key}", f"[{', '.join(self.position_names)}]"
        if not self.positions:
            raise ConfigError(key, f"is empty: give at least one {form}")
        for k, point in enumerate(self.positions):
            if len(point) != len(self.position_names) or not all(
                    math.isfinite(v) for v in point):
                raise ConfigError(f"{key}[{k}]", f"must be a finite {form}, got {point}")

    def check_selection(self, prefix: str) -> None:
        """``only`` indices into :attr:`positions`; ``order`` a policy, null or a
        permutation of the selected instances."""
        n, noun = len(self.positions), self.instance_noun
        check_indices(f"{prefix}only", self.only, n, noun)
        if isinstance(self.order, str):
            if self.order not in ORDER_POLICIES:
                raise ConfigError(f"{prefix}order", f"unknown order '{self.order}', valid: "
                                  f"{', '.join(ORDER_POLICIES)} or a list of {noun} indices")
        elif self.order is not None:
            if not isinstance(self.order, list) or not all(
                    isinstance(i, int) and not isinstance(i, bool) for i in self.order):
                raise ConfigError(f"{prefix}order", f"must be {', '.join(ORDER_POLICIES)}, "
                                  f"a list of {noun} indices or null, got {self.order!r}")
            check_indices(f"{prefix}order", self.order, n, noun)
            self._check_permutation(f"{prefix}order")

    def _check_permutation(self, key: str) -> None:
        """An explicit ``order`` lists every selected instance (``only``, or all)
        once: ``expand`` would append one left out and drop one not selected."""
        n, noun = len(self.positions), self.instance_noun
        selected = list(range(n)) if self.only is None else list(self.only)
        missing = [k for k in selected if k not in self.order]
        extra = [k for k in self.order if k not in selected]
        if not (missing or extra):
            return
        which = "task.only" if self.only is not None else f"all {n} {noun}s"
        wrong = [f"missing {missing}"] if missing else []
        wrong += [f"{extra} not selected"] if extra else []
        raise ConfigError(key, f"{self.order} must order the selected {noun}s {selected} "
                               f"({which}), each once: {', '.join(wrong)}")

    def check_start(self, prefix: str) -> None:
        """``start`` a point (x, y, z)."""
        if len(self.start) != 3:
            raise ConfigError(f"{prefix}start", f"must be [x, y, z], got {self.start}")

    def check_variations(self, prefix: str) -> None:
        """``tool_masses`` and ``durations``: null, or distinct values > 0."""
        distinct_positive(f"{prefix}tool_masses", self.tool_masses, "kg", "mass",
                           "[tool_mass]")
        distinct_positive(f"{prefix}durations", self.durations, "s", "duration",
                           f"the nominal {' + '.join(self.phase_keys)}")


def task_section(values: Mapping[str, Any], prefix: str = "task.") -> TaskConf:
    """The ``task`` section of a composed config as the dataclass its ``name`` chooses.

    The task's module is imported (:func:`cmpx.task_model.load_task`) and
    its section's dataclass (:attr:`cmpx.task_model.TaskModel.conf`) typed
    with ``values``, as the rest of the config is typed: a key it does not
    have, a value of the wrong type or a key given no value is bad input
    naming the key.

    Parameters
    ----------
    values : mapping
        The section as composed (plain containers).
    prefix : str
        The section's key with its dot, which every error names.

    Returns
    -------
    TaskConf
        An instance of the task's dataclass.

    Raises
    ------
    ConfigError
        An unknown ``task.name``, a task whose ``conf`` is not a
        :class:`TaskConf` dataclass, an unknown key, a wrong type or a key
        without a value.
    """
    # imported by name (as the registry imports a part): the task modules sit
    # above the config in the layers
    model = importlib.import_module("cmpx.task_model").load_task(values.get("name"))
    section = model.conf
    if not (isinstance(section, type) and issubclass(section, TaskConf)
            and dataclasses.is_dataclass(section)):
        raise ConfigError(f"{prefix}name", f"{values.get('name')}: its conf, {section!r}, is "
                          "not a dataclass subclassing cmpx.config.TaskConf")
    try:
        node = OmegaConf.merge(OmegaConf.structured(section), dict(values))
    except OmegaConfBaseException as exc:
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
        noise = ("full_key:", "object_type=", "reference_type=")
        message = " ".join(ln for ln in lines if not ln.startswith(noise))
        raise ConfigError(f"{prefix}{exc.full_key}", message) from None
    for key in node.keys():
        if OmegaConf.is_missing(node, key):
            raise ConfigError(f"{prefix}{key}", "has no value: a group file must give every "
                              "key of its section (or extend the default with a defaults "
                              "list)")
    return OmegaConf.to_object(node)


@dataclass
class NoiseConf:
    """What differs from seed to seed: sensor noise and the arm's joint friction
    (``noise`` in ``configs/common.yaml``).

    Each simulation draws its noise from its own generator, seeded by (seed,
    hole, epoch), so a hole's numbers do not depend on its batch; the friction
    is drawn once per seed (one robot) for all holes.
    """

    position_std: float = MISSING
    velocity_std: float = MISSING
    friction_spread: float = MISSING

    def check(self, prefix: str) -> None:
        """Raise :class:`ConfigError` for a value out of range."""
        for name in ("position_std", "velocity_std", "friction_spread"):
            non_negative(prefix, self, name)


@dataclass
class ExportConf:
    """``cmpx export-robot`` (``configs/export-robot.yaml``): where the arm's
    model file and its ``robot=mjcf`` config go. Only that command reads it;
    its values (null) are in ``configs/common.yaml``."""

    dir: str | None = MISSING  # <dir>/robot/<name>.xml and <name>.yaml
    name: str | None = MISSING  # null: <robot.name>_file


@dataclass
class CmpxConf:
    """The whole configuration of one cmpx command (``configs/common.yaml``
    and the groups it names)."""

    seed: int = MISSING
    nthread: int = MISSING
    engine: str = MISSING
    resume: bool = MISSING
    robot: RobotConf = MISSING
    controller: ControllerConf = MISSING
    learner: LearnerConf = MISSING
    database: DatabaseConf = MISSING
    task: Any = MISSING  # a TaskConf: the dataclass task.name chooses (task_section)
    log: LogConf = MISSING
    noise: NoiseConf = MISSING
    collide: CollideConf = MISSING
    stability: StabilityConf = MISSING
    bench: BenchConf = MISSING
    render: RenderConf = MISSING
    rl: RlConf = MISSING
    export: ExportConf = MISSING

    def __post_init__(self) -> None:
        # The task section arrives untyped (each task has its own keys); its
        # name chooses its dataclass here, when OmegaConf builds the config.
        if isinstance(self.task, Mapping):
            self.task = task_section(self.task)


SECTIONS = ("robot", "controller", "learner", "database", "task", "log", "collide",
            "stability", "bench", "noise", "render", "rl")
