"""The sections of the schema that only some commands read: what a run logs,
``cmpx render``, ``cmpx collide``, ``cmpx stability``, ``cmpx bench`` and
``cmpx rl`` (typed, without values; each ``check`` names the key it rejects).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from omegaconf import MISSING

from cmpx.config.ranges import non_negative, positive
from cmpx.errors import ConfigError
from cmpx.registry import RL_METHODS, STABILITY_AXES

#: Where ``cmpx rl``'s search starts.
RL_INITS = ("zero", "database")


@dataclass
class LogConf:
    """What a run records besides its CSV tables (``log`` in ``configs/common.yaml``)."""

    rate_hz: float = MISSING
    mcap: bool = MISSING
    scene: bool = MISSING
    progress: bool = MISSING

    def check(self, prefix: str) -> None:
        """Raise :class:`ConfigError` for a value out of range."""
        positive(prefix, self, "rate_hz")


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
            positive(prefix, self, name)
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
            positive(prefix, self, name)
        non_negative(prefix, self, "friction")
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
            positive(prefix, self, name)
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
        RL_METHODS.check(self.method)  # a method of your own: imported
        if self.init not in RL_INITS:
            raise ConfigError(f"{prefix}init", f"unknown init '{self.init}', "
                              f"valid: {', '.join(RL_INITS)}")
        if self.budget < 1:
            raise ConfigError(f"{prefix}budget", f"must be >= 1 rollout, got {self.budget}")
        if self.population < 2:
            raise ConfigError(f"{prefix}population", f"must be >= 2, got {self.population}")
        for name in ("sigma0", "pibb_eliteness"):
            positive(prefix, self, name)
        if not (0.0 < self.pibb_covariance_rate <= 1.0):
            raise ConfigError(f"{prefix}pibb_covariance_rate",
                              f"must be in (0, 1], got {self.pibb_covariance_rate}")
        if not (0.0 <= self.pibb_min_relative_variance <= 1.0):
            raise ConfigError(f"{prefix}pibb_min_relative_variance",
                              f"must be in [0, 1], got {self.pibb_min_relative_variance}")
