"""Controllers: the compliant impedance law of eq 11 (pure numpy over a batch)."""

from cmpx.control.impedance import (
    ControlOutput,
    ImpedanceGains,
    ImpedanceWork,
    OrientationError,
    critical_damping,
    gain_vectors,
    impedance_torque,
    null_space_projector,
    orientation_error,
    task_inertia,
)

__all__ = [
    "ControlOutput",
    "ImpedanceGains",
    "ImpedanceWork",
    "OrientationError",
    "critical_damping",
    "gain_vectors",
    "impedance_torque",
    "null_space_projector",
    "orientation_error",
    "task_inertia",
]
