"""Controllers: the compliant impedance law of eq 11 (pure numpy over a batch)."""

from cmpx.control.impedance import (
    ControlOutput,
    ImpedanceGains,
    critical_damping,
    impedance_torque,
    null_space_projector,
    orientation_error,
    task_inertia,
)

__all__ = [
    "ControlOutput",
    "ImpedanceGains",
    "critical_damping",
    "impedance_torque",
    "null_space_projector",
    "orientation_error",
    "task_inertia",
]
