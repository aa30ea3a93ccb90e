"""The typed schema of every command's configuration, and its range checks.

The values live in one place: the YAML files under ``configs/`` (a default, its
unit and the reason for it, in a comment next to it). The dataclasses here are
the schema only: every field is typed and has no default (omegaconf's
``MISSING``). Each config group (robot, controller, learner, database, task) has
one dataclass; the sections without a group (log, noise, collide, stability,
bench) take their values from ``configs/common.yaml``.

The schema is registered in Hydra's ConfigStore as ``cmpx_schema``; the primary
configs in ``configs/`` start their defaults list with it, so every group file
and every override is merged onto typed nodes: a typo'd key, a wrong type or a
value a group file leaves out fails while Hydra composes, before any output
directory exists. Ranges (a forgetting factor in (0, 1], positive gains, ...)
are not expressible as types; each section's ``check`` and :func:`validate`
test them and name the offending key.

:func:`default_conf` composes the real YAML (for notebooks and tests), as
``cmpx <command>`` does.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import importlib
import importlib.util
import math
import typing
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from cmpx.errors import ConfigError  # re-exported: cmpx.config.ConfigError

#: The Python package that holds the Hydra configs (``configs/`` in the source
#: tree, shipped as ``cmpx.configs`` in the wheel).
CONFIG_MODULE = "cmpx.configs"

GENERALIZERS = ("gpr", "lwr", "mean")
#: The implementations of the 1 kHz loop (cmpx.execution.execute's ``engine``).
ENGINES = ("auto", "native", "numpy")
#: The 1-DOF loop's axis: the tip's position along x, y, z, or its rotation
#: about them (rx, ry, rz: the orientation channel of the feedback error).
STABILITY_AXES = ("x", "y", "z", "rx", "ry", "rz")
#: The black-box optimisers of ``cmpx rl`` and where their search starts.
RL_METHODS = ("cmaes", "pibb")
RL_INITS = ("zero", "database")

#: The most steps one execution may have (both ends included): 30 s at 1 kHz,
#: 7.5 times the nominal 4 s movement (``task.durations`` and the nominal
#: t_approach + t_insert + t_hold are held to it). Every per-step buffer of an
#: epoch is a numpy array allocated for the epoch's steps up front (none grows
#: by appending), so its memory is its steps times the bytes per step:
#:
#: * per simulation of the batch, 0.46 KB per step at ``log.rate_hz`` 100:
#:   the batch's reference p, dp, ddp (9 x 8 B), the sensor noise (48 B), the
#:   pose errors (48 B), the contact force (8 B), the native loop's reference
#:   copies (48 B), e_p's norms (16 B), the 10 ms peak's sums (16 B), the log,
#:   (4 n + 15) x 8 B per logged step (34 B per step at a stride of 10), and the
#:   MCAP messages built per execution (0.17 KB, measured); 3.4 KB at 1000 Hz,
#:   the log and ``/tf`` at every step;
#: * per step of the run, 2.5 KB: the DMP's rollout of every hole and the
#:   instances' references (13 x 72 B each at one tool mass), the TP's
#:   kernels, activations and gain schedule on the phase (3 x 25 x 8 B).
#:
#: Measured (tracemalloc's peak over one epoch of ``cmpx learn``, 8 to 30 s):
#: 0.41 KB per simulation and 2.6 KB per step (not every buffer is alive at
#: the peak). At 30,001 steps: 13 holes 264 MB (RSS 367 MB); 13 holes x 3
#: tool masses 640 MB; 13 holes at 1000 Hz 1.43 GB; ``task.durations=[1e4]``,
#: 10^7 steps, would need ~79 GB for 13 holes.
MAX_EXECUTION_STEPS = 30_001


def spanning_order(holes: Sequence[Sequence[float]]) -> list[int]:
    """The default learning order of protocol (c): holes that span the layout first.

    The extremes in x and y first (min x, max y, max x, min y), then again and
    again the hole farthest from those already chosen (farthest-point order;
    ties go to the lower index), so that later holes are interpolated, as in
    the paper's Fig. 4(c). For the 13-hole diamond of
    ``configs/task/peg_in_hole.yaml``: the four tips, the centre, the four
    off-axis corners, the four inner neighbours.

    Parameters
    ----------
    holes : sequence of [x, y], shape (H, 2)
        Hole positions [m].

    Returns
    -------
    list of int, length H
        Every index into ``holes`` once, in learning order.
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


@dataclass
class RobotConf:
    """The arm (``configs/robot/``): the module that builds it, its rated
    payload [kg] (the most a tool may weigh), its joints' damping, friction and
    armature, which with the tool the torque primitives learn; the arm's own
    gravity is compensated (gravcomp), as the robot's own controller does
    (cmpx/sim/robots.py, docs/adding-a-robot.md)."""

    name: str = MISSING
    module: str = MISSING
    rated_payload: float = MISSING
    joint_damping: float = MISSING
    frictionloss: float | None = MISSING
    armature: float = MISSING
    gravcomp: bool = MISSING
    timestep: float = MISSING

    def check(self, prefix: str) -> None:
        """Raise :class:`ConfigError` for a value out of range; ``prefix`` is
        the section's key with its dot (``"robot."``).

        ``name`` must be the name the module's ``ROBOT`` declares
        (:class:`cmpx.sim.robots.RobotModel`), so that a run is labelled with
        the arm it simulates. The module is imported (with MuJoCo, ~0.1 s);
        no model is built.
        """
        _positive(prefix, self, "timestep")
        _positive(prefix, self, "rated_payload")
        for name in ("joint_damping", "armature"):
            _non_negative(prefix, self, name)
        if self.frictionloss is not None:
            _non_negative(prefix, self, "frictionloss")
        try:
            found = importlib.util.find_spec(self.module)
        except (ImportError, ValueError):
            found = None
        if found is None:
            raise ConfigError(f"{prefix}module", f"no Python module '{self.module}' "
                                                 "(the module that defines ROBOT)")
        declared = _declared_robot_name(f"{prefix}module", self.module)
        if self.name != declared:
            raise ConfigError(f"{prefix}name", f"must be '{declared}', the name "
                              f"{self.module}.ROBOT declares, got '{self.name}'")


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
            _positive(prefix, self, name)
        for name in ("ki", "kn"):
            _non_negative(prefix, self, name)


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
            _positive(prefix, self, "q_filter_cutoff")
        if self.q_filter_order < 1:
            raise ConfigError(f"{prefix}q_filter_order",
                              f"must be >= 1, got {self.q_filter_order}")
        if self.n_kernels < 2:
            raise ConfigError(f"{prefix}n_kernels", f"must be >= 2, got {self.n_kernels}")
        if not (0.0 < self.forgetting <= 1.0):
            raise ConfigError(f"{prefix}forgetting", f"must be in (0, 1], got {self.forgetting}")
        for name in ("alpha_t", "e_c"):
            _positive(prefix, self, name)
        for name in ("beta_t", "alpha_r", "beta_r"):
            _non_negative(prefix, self, name)
        if self.kernel_width is not None:
            _positive(prefix, self, "kernel_width")
        if self.max_epochs < 1:
            raise ConfigError(f"{prefix}max_epochs", f"must be >= 1, got {self.max_epochs}")
        if self.max_covariance is not None:
            _positive(prefix, self, "max_covariance")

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
        ``T`` at most :data:`MAX_EXECUTION_STEPS` steps, ``2 pi / T >=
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
    generalizer: str = MISSING
    lwr_bandwidth: float = MISSING
    gpr_restarts: int = MISSING

    def check(self, prefix: str) -> None:
        """Raise :class:`ConfigError` for a value out of range."""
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
            _positive(prefix, self, name)


#: The learning-order policies of protocol (c) besides an explicit list (task.order).
ORDER_POLICIES = ("spanning", "uncertainty", "random")


@dataclass
class TaskConf:
    """Peg-in-hole at a set of hole positions, the task parameter c of eq 23
    (``configs/task/``): the holes, the start pose, the hole block, the tool
    and the timing of the demonstrated movement."""

    name: str = MISSING
    holes: list[list[float]] = MISSING
    only: list[int] | None = MISSING
    # null | spanning | uncertainty | random | a list of hole indices (checked in check())
    order: Any = MISSING
    hole_top_z: float = MISSING
    start: list[float] = MISSING
    approach_height: float = MISSING
    insertion_depth: float = MISSING
    hole_depth: float = MISSING
    clearance: float = MISSING
    chamfer: float = MISSING
    peg_size: float = MISSING
    tool_mass: float = MISSING
    tool_masses: list[float] | None = MISSING
    t_approach: float = MISSING
    t_insert: float = MISSING
    t_hold: float = MISSING
    durations: list[float] | None = MISSING
    dmp: DmpConf = MISSING

    @property
    def masses(self) -> list[float]:
        """The tool masses of the task's instances [kg]: ``tool_masses``, or
        ``[tool_mass]`` when it is null."""
        return [float(m) for m in self.tool_masses] if self.tool_masses is not None \
            else [float(self.tool_mass)]

    @property
    def nominal_duration(self) -> float:
        """The demonstrated movement's total [s]: ``t_approach + t_insert + t_hold``."""
        return float(self.t_approach + self.t_insert + self.t_hold)

    @property
    def duration_list(self) -> list[float]:
        """The movement durations of the task's instances [s]: ``durations``, or
        the nominal one (:attr:`nominal_duration`) when it is null."""
        return [float(d) for d in self.durations] if self.durations is not None \
            else [self.nominal_duration]

    def check(self, prefix: str) -> None:
        """Raise :class:`ConfigError` for a value out of range (the dmp too)."""
        if not self.holes:
            raise ConfigError(f"{prefix}holes", "is empty: give at least one [x, y]")
        for k, hole in enumerate(self.holes):
            if len(hole) != 2 or not all(math.isfinite(v) for v in hole):
                raise ConfigError(f"{prefix}holes[{k}]", f"must be a finite [x, y], got {hole}")
        _check_indices(f"{prefix}only", self.only, len(self.holes))
        if isinstance(self.order, str):
            if self.order not in ORDER_POLICIES:
                raise ConfigError(f"{prefix}order", f"unknown order '{self.order}', valid: "
                                  f"{', '.join(ORDER_POLICIES)} or a list of hole indices")
        elif self.order is not None:
            if not isinstance(self.order, list) or not all(
                    isinstance(i, int) and not isinstance(i, bool) for i in self.order):
                raise ConfigError(f"{prefix}order", f"must be {', '.join(ORDER_POLICIES)}, "
                                  f"a list of hole indices or null, got {self.order!r}")
            _check_indices(f"{prefix}order", self.order, len(self.holes))
            self._check_permutation(f"{prefix}order")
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
        _distinct_positive(f"{prefix}tool_masses", self.tool_masses, "kg", "mass",
                           "[tool_mass]")
        _distinct_positive(f"{prefix}durations", self.durations, "s", "duration",
                           "the nominal t_approach + t_insert + t_hold")
        if self.insertion_depth > self.hole_depth:
            raise ConfigError(
                f"{prefix}insertion_depth",
                f"{self.insertion_depth} is deeper than hole_depth={self.hole_depth}",
            )
        self.dmp.check(f"{prefix}dmp.")

    def _check_permutation(self, key: str) -> None:
        """An explicit ``order`` lists every selected hole (``only``, or all) once:
        ``expand`` would append a hole left out and drop one not selected."""
        selected = list(range(len(self.holes))) if self.only is None else list(self.only)
        missing = [k for k in selected if k not in self.order]
        extra = [k for k in self.order if k not in selected]
        if not (missing or extra):
            return
        which = "task.only" if self.only is not None else f"all {len(self.holes)} holes"
        wrong = [f"missing {missing}"] if missing else []
        wrong += [f"{extra} not selected"] if extra else []
        raise ConfigError(key, f"{self.order} must order the selected holes {selected} "
                               f"({which}), each once: {', '.join(wrong)}")


@dataclass
class LogConf:
    """What a run records besides its CSV tables (``log`` in ``configs/common.yaml``)."""

    rate_hz: float = MISSING
    mcap: bool = MISSING
    scene: bool = MISSING
    progress: bool = MISSING

    def check(self, prefix: str) -> None:
        """Raise :class:`ConfigError` for a value out of range."""
        _positive(prefix, self, "rate_hz")


#: The video formats of ``cmpx render``.
RENDER_FORMATS = ("mp4", "gif")


@dataclass
class RenderConf:
    """``cmpx render``: one execution of a run drawn offscreen to a video
    (cmpx/commands/render.py; ``render`` in ``configs/common.yaml``). Whether
    ``run``, ``hole``, ``tool_mass`` [kg], ``duration`` [s] and ``epoch`` exist
    in that run is checked where the run is read (cmpx/cli.py)."""

    run: str | None = MISSING
    hole: int = MISSING
    tool_mass: float | None = MISSING
    duration: float | None = MISSING
    epoch: str = MISSING
    format: str = MISSING
    fps: float = MISSING
    width: int = MISSING
    height: int = MISSING
    azimuth: float = MISSING
    elevation: float = MISSING
    distance: float = MISSING

    def check(self, prefix: str) -> None:
        """Raise :class:`ConfigError` for a value out of range."""
        if self.hole < 0:
            raise ConfigError(f"{prefix}hole", f"must be >= 0, got {self.hole}")
        for name in ("tool_mass", "duration"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ConfigError(f"{prefix}{name}", f"must be > 0 or null, got {value}")
        if self.epoch != "last" and not (self.epoch.isdigit() and int(self.epoch) >= 1):
            raise ConfigError(f"{prefix}epoch", f"must be an epoch >= 1 or 'last', "
                              f"got {self.epoch!r}")
        if self.format not in RENDER_FORMATS:
            raise ConfigError(f"{prefix}format", f"must be one of {', '.join(RENDER_FORMATS)}, "
                              f"got {self.format!r}")
        for name in ("fps", "distance"):
            _positive(prefix, self, name)
        for name in ("width", "height"):
            size = getattr(self, name)
            if not 16 <= size <= 4096:
                raise ConfigError(f"{prefix}{name}", f"must be in [16, 4096] px, got {size}")
            if self.format == "mp4" and size % 16:
                # H.264 in yuv420p: ffmpeg would scale the frames to a multiple of 16.
                raise ConfigError(f"{prefix}{name}", f"must be a multiple of 16 px for mp4, "
                                  f"got {size}")


@dataclass
class CollideConf:
    """``cmpx collide``: an unforeseen obstacle on one hole's approach path
    (cmpx/tasks/collision.py), hit by the learned compliant CMP and by stiff
    gains (``collide`` in ``configs/common.yaml``)."""

    hole: int = MISSING
    at: float = MISSING
    thickness: float = MISSING
    width: float = MISSING
    above_path: float = MISSING
    solref: list[float] = MISSING
    solimp: list[float] = MISSING
    friction: float = MISSING
    max_epochs: int = MISSING
    stiff_kp_pos: list[float] = MISSING
    impact_window: float = MISSING

    def check(self, prefix: str) -> None:
        """Raise :class:`ConfigError` for a value out of range (``hole`` against
        the task's holes is checked where both are known, cmpx/cli.py)."""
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


@dataclass
class StabilityConf:
    """The stability check of Section III-C, eqs 18-20 (``cmpx stability``;
    ``stability`` in ``configs/common.yaml``)."""

    band_low: float = MISSING
    band_high: float = MISSING
    axis: str = MISSING
    amplitude: float = MISSING
    amplitude_rot: float = MISSING
    chirp_duration: float = MISSING
    chirp_f0: float = MISSING
    chirp_f1: float = MISSING
    bandwidth: float = MISSING

    def check(self, prefix: str) -> None:
        """Raise :class:`ConfigError` for a value out of range."""
        for name in ("band_low", "band_high", "amplitude", "amplitude_rot", "chirp_duration",
                     "chirp_f0",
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
    """The throughput benchmark (``cmpx bench``, cmpx/commands/bench.py;
    ``bench`` in ``configs/common.yaml``)."""

    sizes: list[int] = MISSING
    steps: int | None = MISSING
    naive_steps: int = MISSING
    repeats: int = MISSING

    def check(self, prefix: str) -> None:
        """Raise :class:`ConfigError` for a value out of range."""
        if not self.sizes or any(n < 1 for n in self.sizes):
            raise ConfigError(f"{prefix}sizes", f"must be batch sizes >= 1, got {self.sizes}")
        if self.steps is not None and self.steps < 1:
            raise ConfigError(f"{prefix}steps", f"must be >= 1 (or null), got {self.steps}")
        for name in ("naive_steps", "repeats"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{prefix}{name}", f"must be >= 1, got {getattr(self, name)}")


@dataclass
class RlConf:
    """``cmpx rl``: the TP weights optimised by rollouts alone, CMA-ES or PI^BB
    (cmpx/rl/; ``configs/rl/``)."""

    method: str = MISSING
    init: str = MISSING
    budget: int = MISSING
    population: int = MISSING
    sigma0: float = MISSING
    stop_at_e_c: bool = MISSING
    pibb_eliteness: float = MISSING
    pibb_covariance_rate: float = MISSING
    pibb_min_relative_variance: float = MISSING

    def check(self, prefix: str) -> None:
        """Raise :class:`ConfigError` for a value out of range (``init=database``
        without a database is checked where the command is known, cmpx/cli.py)."""
        for key, valid in (("method", RL_METHODS), ("init", RL_INITS)):
            if getattr(self, key) not in valid:
                raise ConfigError(f"{prefix}{key}", f"unknown {key} '{getattr(self, key)}', "
                                  f"valid: {', '.join(valid)}")
        if self.budget < 1:
            raise ConfigError(f"{prefix}budget", f"must be >= 1 rollout, got {self.budget}")
        if self.population < 2:
            raise ConfigError(f"{prefix}population", f"must be >= 2, got {self.population}")
        for name in ("sigma0", "pibb_eliteness"):
            _positive(prefix, self, name)
        if not (0.0 < self.pibb_covariance_rate <= 1.0):
            raise ConfigError(f"{prefix}pibb_covariance_rate",
                              f"must be in (0, 1], got {self.pibb_covariance_rate}")
        if not (0.0 <= self.pibb_min_relative_variance <= 1.0):
            raise ConfigError(f"{prefix}pibb_min_relative_variance",
                              f"must be in [0, 1], got {self.pibb_min_relative_variance}")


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
            _non_negative(prefix, self, name)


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
    task: TaskConf = MISSING
    log: LogConf = MISSING
    noise: NoiseConf = MISSING
    collide: CollideConf = MISSING
    stability: StabilityConf = MISSING
    bench: BenchConf = MISSING
    render: RenderConf = MISSING
    rl: RlConf = MISSING


SECTIONS = ("robot", "controller", "learner", "database", "task", "log", "collide",
            "stability", "bench", "noise", "render", "rl")


def default_conf(overrides: Sequence[str] = (), command: str = "learn") -> CmpxConf:
    """The configuration of ``cmpx <command> <overrides>``, composed from the YAML.

    For notebooks and tests: the same composition as the command line (the
    package's ``configs/``, the schema first), validated. Each call returns
    fresh dataclasses, so a caller may change them.

    Parameters
    ----------
    overrides : sequence of str
        Hydra overrides (``key=value``, ``group=option``), as on the command line.
    command : str
        The primary config, ``configs/<command>.yaml``.

    Returns
    -------
    CmpxConf
        The validated config (Hydra's own ``hydra`` node left out).

    Raises
    ------
    ConfigError
        A value out of range.
    omegaconf.errors.OmegaConfBaseException, hydra.errors.HydraException
        An override that names no key, has the wrong type, or does not parse.
    """
    return copy.deepcopy(_composed(command, tuple(overrides)))


@functools.lru_cache(maxsize=16)
def _composed(command: str, overrides: tuple[str, ...]) -> CmpxConf:
    # Composing and validating costs ~0.3 s; tests compose the same config many times.
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    register()
    # Hydra's compose API needs its global state to itself: a running Hydra app's
    # (or an enclosing initialize block's) is set aside and put back.
    running = GlobalHydra.instance().hydra if GlobalHydra.instance().is_initialized() else None
    GlobalHydra.instance().clear()
    try:
        with initialize_config_module(CONFIG_MODULE, version_base="1.3", job_name=command):
            return to_conf(compose(command, overrides=list(overrides)))
    finally:
        if running is not None:
            GlobalHydra.instance().clear()
            GlobalHydra.instance().initialize(running)


def _declared_robot_name(key: str, module: str) -> str:
    """The name ``module``'s ``ROBOT`` declares; a :class:`ConfigError` under
    ``key`` (``robot.module``) if the module fails to import or defines none."""
    from cmpx.sim.robots import RobotModel  # MuJoCo: only once a robot is checked

    try:
        robot = getattr(importlib.import_module(module), "ROBOT", None)
    except Exception as exc:  # a robot module of the user's own: any failure is bad input
        first = (str(exc).splitlines() or [""])[0]
        raise ConfigError(key, f"'{module}' fails to import: {type(exc).__name__}: "
                               f"{first}") from exc
    if not isinstance(robot, RobotModel):
        raise ConfigError(key, f"'{module}' defines no ROBOT (a cmpx.sim.robots.RobotModel)")
    return robot.name


def _positive(prefix: str, obj: Any, name: str) -> None:
    value = getattr(obj, name)
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{prefix}{name}", f"must be > 0, got {value}")


def _distinct_positive(key: str, values, unit: str, what: str, null_means: str) -> None:
    """A list of task-instance values (null allowed): not empty, each finite and
    > 0, none twice."""
    if values is None:
        return
    if not values:
        raise ConfigError(key, f"is empty: give at least one {what} [{unit}], or null for "
                               f"{null_means}")
    for k, v in enumerate(values):
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"{key}[{k}]", f"must be > 0 {unit}, got {v}")
    if len(set(values)) != len(values):
        raise ConfigError(key, f"lists a {what} twice: {values}")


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

    Parameters
    ----------
    cfg : DictConfig
        A config composed by Hydra (with or without its ``hydra`` node).

    Returns
    -------
    CmpxConf

    Raises
    ------
    omegaconf.errors.MissingMandatoryValue
        A key no YAML file gives a value (a group file that leaves one out).
    omegaconf.errors.ConfigKeyError, omegaconf.errors.ValidationError
        An unknown key or a value of the wrong type.
    ConfigError
        A value out of range (:func:`validate`).
    """
    mine = OmegaConf.masked_copy(cfg, [k for k in cfg.keys() if k != "hydra"])
    plain = OmegaConf.to_container(mine, resolve=True)
    merged = OmegaConf.merge(OmegaConf.structured(CmpxConf), plain)
    missing = _first_missing(merged)
    if missing is not None:
        raise ConfigError(missing, "has no value: a group file must give every key of its "
                                   "section (or extend the default with a defaults list)")
    conf = OmegaConf.to_object(merged)
    assert isinstance(conf, CmpxConf)
    validate(conf)
    return conf


def _first_missing(cfg: DictConfig, prefix: str = "") -> str | None:
    """The full key of the first value left ``???``, or None."""
    for key in cfg.keys():
        if OmegaConf.is_missing(cfg, key):
            return f"{prefix}{key}"
        node = cfg[key]
        if isinstance(node, DictConfig):
            found = _first_missing(node, f"{prefix}{key}.")
            if found is not None:
                return found
    return None


def validate(conf: CmpxConf) -> None:
    """Range checks no type can express.

    Parameters
    ----------
    conf : CmpxConf
        A config whose every value is typed (as :func:`to_conf` returns it).

    Raises
    ------
    ConfigError
        The first value out of range; its message starts with the full key.
    """
    if conf.seed < 0:  # numpy's generators take non-negative seeds only
        raise ConfigError("seed", f"must be >= 0, got {conf.seed}")
    if conf.nthread < 0:
        raise ConfigError("nthread", f"must be >= 0, got {conf.nthread}")
    if conf.engine not in ENGINES:
        raise ConfigError("engine", f"must be one of {', '.join(ENGINES)}, got {conf.engine!r}")
    _check_item_types(conf)
    for name in SECTIONS:
        section = getattr(conf, name)
        section.check(f"{name}.")
    _check_payload(conf.task, conf.robot)
    _check_steps(conf.task, conf.robot.timestep)
    conf.learner.check_sampling("learner.", conf.robot.timestep, conf.task.duration_list)


def _check_item_types(obj: Any, prefix: str = "") -> None:
    """Every list item of the type its field declares, e.g. ``task.tool_masses[0]``
    a number, not ``[1.0, 2.0]``.

    OmegaConf 2.3 merges a nested list into an optional list of scalars
    (``list[float] | None``) without validating its items (it does validate
    them in a list that is not optional, such as ``task.holes``), so
    ``task.tool_masses=[[1.0,2.0]]`` reaches the range checks, whose
    ``math.isfinite`` then fails with "must be real number, not list" and no
    key. Checked here, each item is named.
    """
    hints = _type_hints(type(obj))
    for f in dataclasses.fields(obj):
        value, key = getattr(obj, f.name), f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            _check_item_types(value, f"{key}.")
        elif isinstance(value, list):
            _check_items(key, value, _item_type(hints[f.name]))


@functools.cache
def _type_hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _item_type(hint: Any) -> Any:
    """The item type of a ``list[X]`` or ``list[X] | None`` hint; Any otherwise."""
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    if typing.get_origin(hint) is list:
        return args[0]
    if len(args) == 1 and typing.get_origin(args[0]) is list:  # list[X] | None
        return typing.get_args(args[0])[0]
    return Any


def _check_items(key: str, values: list, item: Any) -> None:
    if item is Any:
        return
    for k, v in enumerate(values):
        if typing.get_origin(item) is list:
            if not isinstance(v, list):
                raise ConfigError(f"{key}[{k}]", f"must be a list, got {v!r}")
            _check_items(f"{key}[{k}]", v, typing.get_args(item)[0])
            continue
        # bool is an int to Python, not to the schema
        accepted = {float: (int, float), int: (int,)}.get(item, (item,))
        if isinstance(v, bool) and item is not bool or not isinstance(v, accepted):
            what = {float: "a number", int: "an integer"}.get(item, item.__name__)
            raise ConfigError(f"{key}[{k}]", f"must be {what}, got {v!r}")


def _check_payload(task: TaskConf, robot: RobotConf) -> None:
    """Every tool mass of the task's instances within the arm's rated payload."""
    keys = ([f"task.tool_masses[{k}]" for k in range(len(task.tool_masses))]
            if task.tool_masses is not None else ["task.tool_mass"])
    for key, mass in zip(keys, task.masses, strict=True):
        if mass > robot.rated_payload:
            raise ConfigError(key, f"{mass:g} kg is more than the {robot.name}'s rated payload, "
                                   f"robot.rated_payload={robot.rated_payload:g} kg")


def _check_steps(task: TaskConf, timestep: float) -> None:
    """Every instance's execution at most :data:`MAX_EXECUTION_STEPS` steps, so
    that an epoch's per-step buffers stay bounded (the arithmetic there)."""
    if task.durations is not None:
        keys = [f"task.durations[{k}]" for k in range(len(task.durations))]
        what = ["" for _ in keys]
    else:  # the nominal duration: name its longest phase, the one to shorten
        phases = {name: getattr(task, name) for name in ("t_approach", "t_insert", "t_hold")}
        keys = [f"task.{max(phases, key=phases.get)}"]
        what = [" (the nominal t_approach + t_insert + t_hold)"]
    longest = (MAX_EXECUTION_STEPS - 1) * timestep
    for key, duration, note in zip(keys, task.duration_list, what, strict=True):
        steps = int(round(duration / timestep)) + 1  # cmpx.learner.steps_of
        if steps > MAX_EXECUTION_STEPS:
            raise ConfigError(key, f"a movement of {duration:g} s{note} is {steps} steps at "
                              f"robot.timestep {timestep:g} s; an execution has at most "
                              f"{MAX_EXECUTION_STEPS} ({longest:g} s), so that an epoch's "
                              "per-step buffers stay bounded")


def register() -> None:
    """Register the schema the primary configs name first, and ``${cmpx_root:...}``."""
    ConfigStore.instance().store(name="cmpx_schema", node=CmpxConf)
    importlib.import_module("cmpx.seeding").register_resolver()  # the seeding options' paths
