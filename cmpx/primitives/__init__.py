"""Pure-numpy primitives of compliant movement primitives (Petric et al., Sections III-A/B).

* :class:`PhaseKernels` -- phase (eq 6) and Gaussian kernels (eq 5), shared by DMP and TP.
* :func:`recursive_update` -- recursive regression of eqs 8-9 / 13-14.
* :class:`DMP` -- discrete movement primitive of eqs 2-4, fitted by eqs 7-10 or batch LS.
* :class:`TorquePrimitive`, :func:`feedback_error` -- torque primitive of eq 12, eqs 13-15.
"""

from .basis import PhaseKernels
from .dmp import DMP, Desired, DMPState, forcing_term
from .regression import (
    covariance_update,
    global_least_squares,
    recursive_update,
    weighted_least_squares,
)
from .torque_primitive import TorquePrimitive, feedback_error

__all__ = [
    "DMP",
    "DMPState",
    "Desired",
    "PhaseKernels",
    "TorquePrimitive",
    "covariance_update",
    "feedback_error",
    "forcing_term",
    "global_least_squares",
    "recursive_update",
    "weighted_least_squares",
]
