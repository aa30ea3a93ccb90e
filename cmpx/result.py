"""A run's config, tables and database, as :func:`cmpx.run` and
:func:`cmpx.load_run` return them."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cmpx.config import CmpxConf


@dataclass
class Run:
    """One run of a protocol or of ``rl``: its config, tables and database.

    Attributes
    ----------
    command : str
        ``learn``, ``loo``, ``expand`` or ``rl``.
    conf : CmpxConf
        The composed config.
    summary : pandas.DataFrame
        ``summary.csv``: one row per task instance.
    epochs : pandas.DataFrame or None
        ``epochs.csv``, one row per instance per epoch (the protocols).
    rollouts : pandas.DataFrame or None
        ``rollouts.csv``, one row per rollout (``rl``).
    database : cmpx.Database or None
        The database the run wrote (``learn``, ``expand``, ``rl``), or the one
        ``loo`` generalized from.
    directory : pathlib.Path or None
        Where its files are; None for a run kept in memory.
    results : dict of str to list
        The protocols' :class:`cmpx.learner.HoleResult` per protocol, in the
        order of the printed table (empty for a run read back from disk).
    instances : cmpx.output.rows.Instances or None
        The run's task instances (holes x tool masses x durations).
    info : dict
        Facts of a run made here: the protocols' ``wall`` and ``logging`` (the
        MCAP log's share) [s]; ``rl``'s (:func:`cmpx.rl.runs.run_rl`).
    """

    command: str
    conf: CmpxConf
    summary: Any
    epochs: Any = None
    rollouts: Any = None
    database: Any = None
    directory: Path | None = None
    results: dict = field(default_factory=dict)
    instances: Any = None
    info: dict = field(default_factory=dict)
