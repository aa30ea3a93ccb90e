"""Structured configs: the schema every command's Hydra config is composed onto.

Each config group (robot, controller, learner, database, task) has one dataclass
here, registered in Hydra's ConfigStore. The primary configs in ``configs/``
start their defaults list with ``cmpx_schema``, so every group file and every
override is merged onto typed nodes: a typo'd key or a wrong type fails while
Hydra composes, before any output directory exists. Ranges (a forgetting
factor in (0, 1], positive gains, ...) are not expressible as types and are
checked by :func:`validate`, which names the offending key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

GENERALIZERS = ("gpr", "lwr", "mean")


class ConfigError(ValueError):
    """A config value that is well-typed but out of range; the message names the key."""

    def __init__(self, key: str, message: str):
        self.key = key
        super().__init__(f"{key}: {message}")


def default_holes() -> list[list[float]]:
    """The paper's 13 holes: a diamond on a 5 cm grid, the points (i, j) with
    |i| + |j| <= 2, centred at (0.55, 0) m in the robot base frame.

    Ordered row by row in x, then y: index 0 is the tip nearest the robot
    (0.45, 0), index 6 the centre (0.55, 0), index 12 the far tip (0.65, 0).
    """
    centre = (0.55, 0.0)
    spacing = 0.05
    holes = []
    for i in range(-2, 3):
        for j in range(-2, 3):
            if abs(i) + abs(j) <= 2:
                holes.append([round(centre[0] + i * spacing, 6), round(centre[1] + j * spacing, 6)])
    return holes


def spanning_order(holes: list[list[float]]) -> list[int]:
    """The default learning order of protocol (c): holes that span the layout
    first, so that later holes are interpolated (as in the paper's Fig. 4(c)).

    The extremes in x and y first (min x, max y, max x, min y), then again and
    again the hole farthest from those already chosen (farthest-point order;
    ties go to the lower index). For the 13-hole diamond: the four tips, the
    centre, the four off-axis corners, the four inner neighbours.
    """
    pts = np.asarray(holes, dtype=float)
    order: list[int] = []
    for k in (int(np.argmin(pts[:, 0])), int(np.argmax(pts[:, 1])),
              int(np.argmax(pts[:, 0])), int(np.argmin(pts[:, 1]))):
        if k not in order:
            order.append(k)
    while len(order) < len(pts):
        dist = np.linalg.norm(pts[:, None, :] - pts[None, order, :], axis=-1).min(axis=1)
        dist[order] = -1.0
        order.append(int(np.argmax(np.round(dist, 9))))  # rounding: ties by index
    return order


#: The implementations of the 1 kHz loop (cmpx.execution.execute's ``engine``).
ENGINES = ("auto", "native", "numpy")

@dataclass
class RobotConf:
    """The arm (issue: simulation). Friction and damping are what, with the tool,
    the torque primitives learn; the arm's own gravity is compensated (gravcomp),
    as the LWR-4's controller does."""

    name: str = "lwr4"
    joint_damping: float = 0.5  # Nm s/rad
    frictionloss: float = 0.5  # Nm
    armature: float = 0.1  # kg m^2
    gravcomp: bool = True
    timestep: float = 0.001  # s; the LWR-4's FRI runs at 1 kHz

    def check(self, prefix: str) -> None:
        _positive(prefix, self, "timestep")
        for name in ("joint_damping", "frictionloss", "armature"):
            _non_negative(prefix, self, name)


@dataclass
class ControllerConf:
    """Gains of the impedance law, eq 11."""

    name: str = "compliant"
    kp_pos: float = 500.0  # N/m, K_p for position
    kp_rot: float = 30.0  # Nm/rad, K_p for orientation
    damping_ratio: float = 1.0  # K_d from this ratio and the task-space inertia
    ki: float = 0.0  # K_i on the acceleration error, kg
    kn: float = 1.0  # K_n, null-space joint damping, Nm s/rad

    def check(self, prefix: str) -> None:
        for name in ("kp_pos", "kp_rot", "damping_ratio"):
            _positive(prefix, self, name)
        for name in ("ki", "kn"):
            _non_negative(prefix, self, name)


@dataclass
class LearnerConf:
    """The torque-primitive learner, eqs 12-15 and 21."""

    n_kernels: int = 25  # N of eq 12
    forgetting: float = 0.995  # lambda of eq 14
    alpha_t: float = 20.0  # eq 15, 1/s^2-like gain on the position error
    beta_t: float = 20.0  # eq 15, gain on the velocity error
    # Kernel width d of eq 5. null: widths tied to the centre spacing,
    # h_i = 1/(c_{i+1} - c_i)^2; the paper's printed d = 1 makes every kernel
    # nearly flat on s in [exp(-alpha_s), 1] (see README, deviations).
    kernel_width: float | None = None
    # Threshold on e_p (eq 21, summed over the steps of one execution, m);
    # calibrated once by `make calibrate` and frozen (configs/learner/default.yaml).
    e_c: float = 23.59
    max_epochs: int = 20
    # true: stop at the first e_p <= e_c (the paper); false: learn on to
    # max_epochs, every epoch recorded, `epochs` still counting to the first e_p <= e_c.
    stop_at_e_c: bool = True
    reset_covariance: bool = True  # P = 1 at the start of every epoch
    # Cap on every P of eq 14 (NOT in the paper; null: eq 14 as printed). With
    # forgetting, a kernel inactive for most of an epoch winds its P up by
    # 1/lambda per step and then takes a near-unit gain; the capped update
    # keeps the paper's gains stable (README, deviations).
    max_covariance: float | None = 1.0

    def check(self, prefix: str) -> None:
        if self.n_kernels < 2:
            raise ConfigError(f"{prefix}n_kernels", f"must be >= 2, got {self.n_kernels}")
        if not (0.0 < self.forgetting <= 1.0):
            raise ConfigError(f"{prefix}forgetting", f"must be in (0, 1], got {self.forgetting}")
        for name in ("alpha_t", "e_c"):
            _positive(prefix, self, name)
        _non_negative(prefix, self, "beta_t")
        if self.kernel_width is not None:
            _positive(prefix, self, "kernel_width")
        if self.max_epochs < 1:
            raise ConfigError(f"{prefix}max_epochs", f"must be >= 1, got {self.max_epochs}")
        if self.max_covariance is not None:
            _positive(prefix, self, "max_covariance")


@dataclass
class DatabaseConf:
    """The database H of eq 22 and its generalizer F of eq 23."""

    path: str | None = None  # a database file written by an earlier run
    generalizer: str = "gpr"  # one of GENERALIZERS
    lwr_bandwidth: float = 0.05  # m, Gaussian width of locally weighted regression
    gpr_restarts: int = 3  # restarts of the GP hyper-parameter optimiser

    def check(self, prefix: str) -> None:
        if self.generalizer not in GENERALIZERS:
            raise ConfigError(
                f"{prefix}generalizer",
                f"unknown generalizer '{self.generalizer}', valid: {', '.join(GENERALIZERS)}",
            )
        _positive(prefix, self, "lwr_bandwidth")
        if self.gpr_restarts < 0:
            raise ConfigError(f"{prefix}gpr_restarts", f"must be >= 0, got {self.gpr_restarts}")


@dataclass
class DmpConf:
    """The Cartesian position DMP, eqs 2-6."""

    n_kernels: int = 25
    alpha_z: float = 48.0
    beta_z: float = 12.0  # alpha_z / 4: critical damping
    alpha_s: float = 2.0  # eq 6; the phase is shared with the torque primitive

    def check(self, prefix: str) -> None:
        if self.n_kernels < 2:
            raise ConfigError(f"{prefix}n_kernels", f"must be >= 2, got {self.n_kernels}")
        for name in ("alpha_z", "beta_z", "alpha_s"):
            _positive(prefix, self, name)


@dataclass
class TaskConf:
    """Peg-in-hole at a set of hole positions (the task parameter c of eq 23)."""

    name: str = "peg_in_hole"
    holes: list[list[float]] = field(default_factory=default_holes)  # [[x, y], ...] m
    only: list[int] | None = None  # indices into holes to run; null: all
    order: list[int] | None = None  # protocol (c); null: spanning_order(holes)
    hole_top_z: float = 0.22  # m, top of the hole block in the base frame
    start: list[float] = field(default_factory=lambda: [0.42, 0.0, 0.42])  # peg tip, m
    approach_height: float = 0.03  # m above the hole top at the end of the approach
    insertion_depth: float = 0.035  # m below the hole top at the end of the insertion
    hole_depth: float = 0.04  # m
    clearance: float = 0.0005  # m per side
    chamfer: float = 0.002  # m
    peg_size: float = 0.02  # m, side of the square peg
    tool_mass: float = 1.5  # kg, NOT gravity-compensated
    t_approach: float = 2.0  # s
    t_insert: float = 1.5  # s
    t_hold: float = 0.5  # s
    dmp: DmpConf = field(default_factory=DmpConf)

    def check(self, prefix: str) -> None:
        if not self.holes:
            raise ConfigError(f"{prefix}holes", "is empty: give at least one [x, y]")
        for k, hole in enumerate(self.holes):
            if len(hole) != 2 or not all(math.isfinite(v) for v in hole):
                raise ConfigError(f"{prefix}holes[{k}]", f"must be a finite [x, y], got {hole}")
        for key in ("only", "order"):
            _check_indices(f"{prefix}{key}", getattr(self, key), len(self.holes))
        if len(self.start) != 3:
            raise ConfigError(f"{prefix}start", f"must be [x, y, z], got {self.start}")
        for name in (
            "hole_depth",
            "insertion_depth",
            "peg_size",
            "t_approach",
            "t_insert",
        ):
            _positive(prefix, self, name)
        for name in ("approach_height", "clearance", "chamfer", "tool_mass", "t_hold"):
            _non_negative(prefix, self, name)
        if self.insertion_depth > self.hole_depth:
            raise ConfigError(
                f"{prefix}insertion_depth",
                f"{self.insertion_depth} is deeper than hole_depth={self.hole_depth}",
            )
        self.dmp.check(f"{prefix}dmp.")


@dataclass
class LogConf:
    """What a run records besides its CSV tables."""

    rate_hz: float = 100.0  # per-step MCAP logging rate; 1000: every step at 1 kHz
    mcap: bool = True  # write run.mcap
    progress: bool = True  # progress line on stderr (only when it is a terminal)

    def check(self, prefix: str) -> None:
        _positive(prefix, self, "rate_hz")


@dataclass
class CollideConf:
    """``cmpx collide``: an unforeseen obstacle on one hole's approach path
    (cmpx/tasks/collision.py), hit by the learned compliant CMP and by stiff gains."""

    hole: int = 12  # index into task.holes (12: the far tip, the longest approach)
    at: float = 0.7  # fraction of the approach where the peg meets the obstacle's near face
    thickness: float = 0.015  # m, along the approach direction
    width: float = 0.12  # m, across it
    above_path: float = 0.08  # m, the obstacle's top above the path there (it stands on the table)
    solref: list[float] = field(default_factory=lambda: [0.02, 1.0])  # time constant s, damping
    solimp: list[float] = field(default_factory=lambda: [0.9, 0.95, 0.001, 0.5, 2.0])
    friction: float = 0.3
    max_epochs: int = 20  # learning the hole's TP (without the obstacle), stopped at e_c
    # Stiff gains without a TP [N/m]; the one whose free-motion mean error is
    # nearest the learned CMP's is the one compared (the LWR-4 allows 5000).
    stiff_kp_pos: list[float] = field(default_factory=lambda: [2500.0, 3000.0, 4000.0, 5000.0])
    impact_window: float = 0.05  # s after the first contact: the impact peak

    def check(self, prefix: str) -> None:
        if self.hole < 0:
            raise ConfigError(f"{prefix}hole", f"must be >= 0, got {self.hole}")
        if not (0.0 < self.at < 1.0):
            raise ConfigError(f"{prefix}at", f"must be in (0, 1), got {self.at}")
        for name in ("thickness", "width", "above_path", "impact_window"):
            _positive(prefix, self, name)
        _non_negative(prefix, self, "friction")
        if len(self.solref) != 2 or not all(math.isfinite(v) and v > 0 for v in self.solref):
            raise ConfigError(f"{prefix}solref", f"must be [timeconst > 0, dampratio > 0], "
                              f"got {self.solref}")
        if (len(self.solimp) != 5 or not all(math.isfinite(v) for v in self.solimp)
                or not 0 < self.solimp[0] <= self.solimp[1] < 1 or self.solimp[2] <= 0):
            raise ConfigError(f"{prefix}solimp", "must be [dmin, dmax, width, midpoint, power] "
                              f"with 0 < dmin <= dmax < 1 and width > 0, got {self.solimp}")
        if self.max_epochs < 1:
            raise ConfigError(f"{prefix}max_epochs", f"must be >= 1, got {self.max_epochs}")
        if not self.stiff_kp_pos or not all(math.isfinite(k) and 0 < k <= 5000
                                            for k in self.stiff_kp_pos):
            raise ConfigError(f"{prefix}stiff_kp_pos", "must be a non-empty list in (0, 5000] N/m "
                              f"(the LWR-4's range), got {self.stiff_kp_pos}")


STABILITY_AXES = ("x", "y", "z")


@dataclass
class StabilityConf:
    """The stability check of Section III-C (``cmpx stability``, cmpx/stability.py)."""

    band_low: float = 0.1  # rad/s, lower edge of the band Omega of eq 19
    band_high: float = 50.0  # rad/s, upper edge
    axis: str = "z"  # Cartesian axis of the 1-DOF loop, one of STABILITY_AXES
    amplitude: float = 20.0  # N, chirp force at the tip identifying P
    chirp_duration: float = 12.0  # s
    chirp_f0: float = 0.05  # Hz, start of the logarithmic chirp
    chirp_f1: float = 12.0  # Hz, its end
    bandwidth: float = 50.0  # rad/s, of the random signals (P validation, Q identification)

    def check(self, prefix: str) -> None:
        for name in ("band_low", "band_high", "amplitude", "chirp_duration", "chirp_f0",
                     "chirp_f1", "bandwidth"):
            _positive(prefix, self, name)
        if self.band_high <= self.band_low:
            raise ConfigError(f"{prefix}band_high",
                              f"must be > band_low={self.band_low}, got {self.band_high}")
        if self.chirp_f1 <= self.chirp_f0:
            raise ConfigError(f"{prefix}chirp_f1",
                              f"must be > chirp_f0={self.chirp_f0}, got {self.chirp_f1}")
        if self.axis not in STABILITY_AXES:
            raise ConfigError(f"{prefix}axis",
                              f"unknown axis '{self.axis}', valid: {', '.join(STABILITY_AXES)}")


@dataclass
class BenchConf:
    """The throughput benchmark (``cmpx bench``, cmpx/commands/bench.py)."""

    # Batch sizes measured: the selected holes repeated (holes x seeds).
    sizes: list[int] = field(default_factory=lambda: [13, 52, 130])
    steps: int | None = None  # steps of each measured epoch; null: a whole epoch of the task
    naive_steps: int = 400  # steps of the per-simulation Python loop (at sizes[0] simulations)
    repeats: int = 5  # measurements of bare and loop per size; the fastest is reported

    def check(self, prefix: str) -> None:
        if not self.sizes or any(n < 1 for n in self.sizes):
            raise ConfigError(f"{prefix}sizes", f"must be batch sizes >= 1, got {self.sizes}")
        if self.steps is not None and self.steps < 1:
            raise ConfigError(f"{prefix}steps", f"must be >= 1 (or null), got {self.steps}")
        for name in ("naive_steps", "repeats"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{prefix}{name}", f"must be >= 1, got {getattr(self, name)}")


@dataclass
class NoiseConf:
    """What differs from seed to seed: sensor noise and the arm's joint friction.

    Each simulation draws its noise from its own generator, seeded by (seed,
    hole, epoch), so a hole's numbers do not depend on its batch; the friction
    is drawn once per seed (one robot) for all holes.
    """

    position_std: float = 5e-5  # m, white noise on the measured tip position (1 kHz)
    velocity_std: float = 2e-3  # m/s, on the measured tip velocity
    friction_spread: float = 0.1  # relative std of each joint's friction loss

    def check(self, prefix: str) -> None:
        for name in ("position_std", "velocity_std", "friction_spread"):
            _non_negative(prefix, self, name)


@dataclass
class CmpxConf:
    """The whole configuration of one cmpx command."""

    seed: int = 0
    nthread: int = 0  # MuJoCo threads of the batch (0: all cores); results do not depend on it
    # The 1 kHz loop: "native" (C, run inside MuJoCo's step, cmpx/native/),
    # "numpy" (the reference), or "auto" (native when a C compiler is there).
    engine: str = "auto"
    # Continue an interrupted protocol in its run directory (hydra.run.dir=...):
    # finished holes are kept, unfinished ones are learned again from the start.
    resume: bool = False
    robot: RobotConf = MISSING
    controller: ControllerConf = MISSING
    learner: LearnerConf = MISSING
    database: DatabaseConf = MISSING
    task: TaskConf = MISSING
    log: LogConf = field(default_factory=LogConf)
    noise: NoiseConf = field(default_factory=NoiseConf)
    collide: CollideConf = field(default_factory=CollideConf)
    stability: StabilityConf = field(default_factory=StabilityConf)
    bench: BenchConf = field(default_factory=BenchConf)


def default_conf() -> CmpxConf:
    """The default configuration as dataclasses (the same as the YAML defaults:
    tests/test_config.py checks it), for notebooks and tests."""
    return CmpxConf(robot=RobotConf(), controller=ControllerConf(), learner=LearnerConf(),
                    database=DatabaseConf(), task=TaskConf())


SECTIONS = ("robot", "controller", "learner", "database", "task", "log", "collide",
            "stability", "bench", "noise")


def _positive(prefix: str, obj: Any, name: str) -> None:
    value = getattr(obj, name)
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{prefix}{name}", f"must be > 0, got {value}")


def _non_negative(prefix: str, obj: Any, name: str) -> None:
    value = getattr(obj, name)
    if not (math.isfinite(value) and value >= 0):
        raise ConfigError(f"{prefix}{name}", f"must be >= 0, got {value}")


def _check_indices(key: str, indices: list[int] | None, n: int) -> None:
    if indices is None:
        return
    if not indices:
        raise ConfigError(key, "is empty: give at least one index or null")
    bad = [i for i in indices if not 0 <= i < n]
    if bad:
        raise ConfigError(key, f"index {bad[0]} out of range for {n} holes (0..{n - 1})")
    if len(set(indices)) != len(indices):
        dup = next(i for i in indices if indices.count(i) > 1)
        raise ConfigError(key, f"index {dup} is repeated")


def to_conf(cfg: DictConfig) -> CmpxConf:
    """Turn a composed config into validated dataclasses.

    The config is merged once more onto a fresh schema so that keys added with
    Hydra's ``+key=value`` (which composition accepts even onto a schema) are
    rejected too; ``hydra`` (Hydra's own node) is left out.
    """
    mine = OmegaConf.masked_copy(cfg, [k for k in cfg.keys() if k != "hydra"])
    plain = OmegaConf.to_container(mine, resolve=True)
    merged = OmegaConf.merge(OmegaConf.structured(CmpxConf), plain)
    conf = OmegaConf.to_object(merged)
    assert isinstance(conf, CmpxConf)
    validate(conf)
    return conf


def validate(conf: CmpxConf) -> None:
    """Range checks no type can express; raises ConfigError naming the key."""
    if conf.nthread < 0:
        raise ConfigError("nthread", f"must be >= 0, got {conf.nthread}")
    if conf.engine not in ENGINES:
        raise ConfigError("engine", f"must be one of {', '.join(ENGINES)}, got {conf.engine!r}")
    for name in SECTIONS:
        section = getattr(conf, name)
        section.check(f"{name}.")


def register() -> None:
    """Register the schema the primary configs name first in their defaults."""
    ConfigStore.instance().store(name="cmpx_schema", node=CmpxConf)
