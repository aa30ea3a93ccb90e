"""The typed schema of every command's configuration, its range checks and its
composition from the YAML.

The values live in one place: the YAML files under ``configs/`` (a default, its
unit and the reason for it, in a comment next to it). The dataclasses of
:mod:`cmpx.config.schema` and :mod:`cmpx.config.sections` are the schema only:
every field is typed and has no default (omegaconf's ``MISSING``). Each config
group (robot, controller, learner, database, task, rl) has one dataclass; the
sections without a group (log, noise, collide, stability, bench, render) take
their values from ``configs/common.yaml``. The names a key accepts from an
extension point (``database.generalizer``, ``rl.method``, ``stability.axis``)
are read from :mod:`cmpx.registry`.

The schema is registered in Hydra's ConfigStore as ``cmpx_schema``
(:mod:`cmpx.config.hydra_compose`); the primary configs in ``configs/`` start their
defaults list with it, so every group file and every override is merged onto
typed nodes: a typo'd key, a wrong type or a value a group file leaves out
fails while Hydra composes, before any output directory exists. Ranges (a
forgetting factor in (0, 1], positive gains, ...) are not expressible as
types; each section's ``check`` and :func:`validate`
(:mod:`cmpx.config.validate`) test them and name the offending key.

:func:`default_conf` composes the real YAML (for notebooks and tests), as
``cmpx <command>`` does.
"""

from cmpx.config.compose import default_conf, to_conf
from cmpx.config.hydra_compose import register
from cmpx.config.schema import (
    ENGINES,
    ORDER_POLICIES,
    SECTIONS,
    CmpxConf,
    ControllerConf,
    DatabaseConf,
    DmpConf,
    LearnerConf,
    NoiseConf,
    RobotConf,
    TaskConf,
)
from cmpx.config.sections import (
    RENDER_FORMATS,
    RL_INITS,
    BenchConf,
    CollideConf,
    LogConf,
    RenderConf,
    RlConf,
    StabilityConf,
)
from cmpx.config.validate import MAX_EXECUTION_STEPS, validate
from cmpx.errors import ConfigError
from cmpx.registry import CONFIG_MODULE

__all__ = [
    "CONFIG_MODULE",
    "ENGINES",
    "MAX_EXECUTION_STEPS",
    "ORDER_POLICIES",
    "RENDER_FORMATS",
    "RL_INITS",
    "SECTIONS",
    "BenchConf",
    "CmpxConf",
    "CollideConf",
    "ConfigError",
    "ControllerConf",
    "DatabaseConf",
    "DmpConf",
    "LearnerConf",
    "LogConf",
    "NoiseConf",
    "RenderConf",
    "RlConf",
    "RobotConf",
    "StabilityConf",
    "TaskConf",
    "default_conf",
    "register",
    "to_conf",
    "validate",
]
