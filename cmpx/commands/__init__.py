"""The commands of the ``cmpx`` console script, one module each.

Each command is a plain function ``(conf, out_dir) -> None`` on validated dataclasses
(:class:`cmpx.config.CmpxConf`) and the run directory Hydra made; the Hydra
plumbing lives in :mod:`cmpx.cli`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from cmpx.errors import InputError  # re-exported: the commands raise it for bad input

if TYPE_CHECKING:
    from cmpx.config import CmpxConf

__all__ = ["COMMANDS", "Command", "InputError"]


@dataclass(frozen=True)
class Command:
    """One sub-command of ``cmpx``.

    Parameters
    ----------
    summary : str
        Its line in ``cmpx --help``.
    entry : str
        ``"module:function"``, imported only when the command runs, so that
        ``cmpx --help`` and bad input stay fast.
    kept : str
        What an interrupted or failed run keeps, completed by its directory.
    """

    summary: str
    entry: str
    #: What an interrupted or failed run keeps, before its directory, for the
    #: line the CLI prints ("interrupted; <kept> <dir>").
    kept: str = "every finished epoch is kept in"

    def run(self, conf: CmpxConf, out_dir: Path) -> None:
        """Import the entry and run it.

        Parameters
        ----------
        conf : cmpx.config.CmpxConf
            The validated config.
        out_dir : Path
            The run directory Hydra made.
        """
        module, function = self.entry.split(":")
        run: Callable[[CmpxConf, Path], None] = getattr(importlib.import_module(module), function)
        run(conf, out_dir)


COMMANDS: dict[str, Command] = {
    "learn": Command("protocol (a): learn every selected hole from an empty database",
                     "cmpx.commands.protocols:learn"),
    "loo": Command("protocol (b): learn each hole from the estimate of the other holes' TPs",
                   "cmpx.commands.protocols:loo"),
    "expand": Command("protocol (c): grow the database hole by hole in task.order",
                      "cmpx.commands.protocols:expand"),
    "stability": Command("the stability check of eqs 18-20 (Fig. 1)",
                         "cmpx.commands.stability:run",
                         "its files are written when it finishes (the models identified so "
                         "far stay in the cache); nothing new is in"),
    "collide": Command("compliant CMP vs stiff control hitting an unforeseen obstacle",
                       "cmpx.commands.collide:run",
                       "its files are written when it finishes; nothing new is in"),
    "rl": Command("the TPs optimised by rollouts alone: CMA-ES or PI^BB (rl.method)",
                  "cmpx.commands.rl:run",
                  "every finished generation is kept (rollouts.csv; summary.csv and "
                  "database.npz, the best TP so far per hole) in"),
    "bench": Command("throughput benchmark of the batched learning loop",
                     "cmpx.commands.bench:run",
                     "bench.csv is written when it finishes; nothing new is in"),
    "render": Command("one execution of a run drawn offscreen to MP4 or GIF",
                      "cmpx.commands.render:run",
                      "the video is written when it finishes; nothing new is in"),
    "export-robot": Command("the arm alone as an MJCF model file, with a robot=mjcf config",
                            "cmpx.commands.export_robot:run",
                            "its files are written when it finishes; what was written is in"),
}
