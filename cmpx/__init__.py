"""cmpx: compliant movement primitives learned in MuJoCo.

A reproduction of Petric et al., "Accelerated Sensorimotor Learning of
Compliant Movement Primitives": a robot arm learns the torque primitives
(eqs 12-15) of a task under low-gain impedance control (eq 11), starting
from zero or from statistical generalization of a database of earlier
primitives (eqs 22-23).

The Python API (docs/python-api.md):

* :func:`cmpx.compose` -- a command's config, validated as the command line does.
* :func:`cmpx.run` -- ``learn``, ``loo``, ``expand`` or ``rl``, in memory or into a
  directory; returns a :class:`cmpx.Run` (its tables as DataFrames, its database).
* :func:`cmpx.load_run` -- a run directory read back.
* :class:`cmpx.Database` -- the database H of eq 22; :class:`cmpx.InputError` --
  bad input, with the command line's one-line message.

The parts: :mod:`cmpx.primitives` (DMPs and TPs, pure numpy),
:mod:`cmpx.control` (eq 11), :mod:`cmpx.sim` (the MuJoCo models, the batch),
:mod:`cmpx.tasks` (the peg-in-hole task), :mod:`cmpx.database` (H and its
generalizers), :mod:`cmpx.output` (what a run writes), :mod:`cmpx.commands`
(the command line's commands).
"""

from cmpx.errors import InputError

__all__ = ["Database", "InputError", "Run", "compose", "load_run", "run"]


def __getattr__(name: str):
    # The API's modules import numpy, MuJoCo and Hydra: loaded on first use, so
    # that `cmpx --help` and a bad command line stay fast.
    if name in ("compose", "load_run", "run"):
        from cmpx import api

        return getattr(api, name)
    if name == "Run":
        from cmpx.result import Run

        return Run
    if name == "Database":
        from cmpx.database import Database

        return Database
    raise AttributeError(f"module 'cmpx' has no attribute {name!r}")
