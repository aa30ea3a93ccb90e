"""What an interrupted run left in its directory, read back to resume it.

A hole is finished when it has a row in ``summary.csv``; its TP, if it
converged, is then already in ``database.npz`` (the writers store the TP
first). Everything else of the run is redone: a hole's numbers do not depend
on which holes share its batch, so redoing an unfinished hole from its start
gives the same numbers as the uninterrupted run.
"""

from __future__ import annotations

import csv
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cmpx.database import Database
from cmpx.learner import HoleResult
from cmpx.output.atomic import fsync_dir
from cmpx.output.tables import EPOCH_COLUMNS

log = logging.getLogger("cmpx")

def no_run_to_resume(directory: Path, files: tuple[str, ...] = ("epochs.csv", "summary.csv"),
                     what: str = "run") -> str | None:
    """Why ``directory`` holds no run to resume, or None if it holds one.

    Parameters
    ----------
    directory : Path
        The run directory given with ``resume=true``.
    files : tuple of str
        The files of which one makes a run to resume (a protocol run's tables;
        ``cmpx rl``'s ``rollouts.csv``).
    what : str
        The run's kind, for the message.

    Returns
    -------
    str or None
        The one-line reason (none of ``files`` is there).
    """
    if any((Path(directory) / name).is_file() for name in files):
        return None
    return (f"resume: no interrupted {what} in {directory} (no {' or '.join(files)}); "
            "give its directory with hydra.run.dir=...")


def set_aside_earlier_run(out_dir: Path, patterns: tuple[str, ...]) -> None:
    """Move an earlier run's files out of the way of a new (not resumed) run.

    They move into ``previous-<n>/`` whole, so the new tables start empty
    (appending to the old ones would mix two runs) and nothing written before
    is lost.

    Parameters
    ----------
    out_dir : pathlib.Path
        The run directory.
    patterns : tuple of str
        Glob patterns of the run's files; nothing happens if none is there.
    """
    earlier = [f for pattern in patterns for f in sorted(Path(out_dir).glob(pattern))]
    if not earlier:
        return
    n = 1 + sum(1 for _ in Path(out_dir).glob("previous-*"))
    aside = Path(out_dir) / f"previous-{n}"
    aside.mkdir()
    for f in earlier:
        os.replace(f, aside / f.name)
    fsync_dir(aside)  # the moves are durable before the new run writes anything
    fsync_dir(out_dir)
    log.info("an earlier run's files in %s moved to %s", out_dir, aside)


#: The config keys (and sections) a resumed run may change: none of them changes
#: a number of the run. ``resume`` itself; ``nthread`` (MuJoCo's threads, which
#: step each simulation alone); ``log`` (what is logged and how often, not what
#: is simulated); and the sections no protocol reads (``render``, ``bench``,
#: ``collide``, ``stability``: the latter only for a line printed at the start).
RESUME_MAY_DIFFER = ("resume", "nthread", "log", "render", "bench", "collide", "stability")


def _flat(node, prefix: str = "") -> dict[str, object]:
    """A nested config as {dotted key: value}; lists are values."""
    if isinstance(node, dict):
        out: dict[str, object] = {}
        for key, value in node.items():
            out.update(_flat(value, f"{prefix}{key}."))
        return out
    return {prefix[:-1]: node}


def config_differences(cfg, directory: Path) -> list[str] | str:
    """The keys whose values differ between a composed config and the run's own.

    Parameters
    ----------
    cfg : omegaconf.DictConfig
        The config ``resume=true`` composed (its ``hydra`` node is ignored).
    directory : Path
        The run directory; Hydra recorded the run's config in
        ``.hydra/config.yaml`` there.

    Returns
    -------
    list of str or str
        The differing dotted keys, in the config's order (empty: the same run),
        excluding :data:`RESUME_MAY_DIFFER`; a key the run's config lacks (added
        to cmpx since) counts as null. Or a one-line reason when the run's
        config cannot be read.
    """
    from omegaconf import OmegaConf

    recorded = Path(directory) / ".hydra" / "config.yaml"
    try:
        theirs = OmegaConf.to_container(OmegaConf.load(recorded), resolve=True)
    except FileNotFoundError:
        return (f"resume: {directory} has no .hydra/config.yaml, so its config cannot be "
                "compared with this one")
    except Exception as exc:  # a YAML or interpolation error in a file someone edited
        return f"resume: {recorded}: cannot be read ({type(exc).__name__}: {exc})"
    mine = OmegaConf.to_container(
        OmegaConf.masked_copy(cfg, [k for k in cfg.keys() if k != "hydra"]), resolve=True)
    a, b = _flat(mine), _flat(theirs if isinstance(theirs, dict) else {})

    def free(key: str) -> bool:
        return any(key == k or key.startswith(k + ".") for k in RESUME_MAY_DIFFER)

    def differs(key: str) -> bool:
        if key not in b:  # a key added since the run was made: null keeps the old behaviour
            return a[key] is not None
        return key not in a or a[key] != b[key]

    keys = list(a) + [k for k in b if k not in a]
    return [k for k in keys if not free(k) and differs(k)]


def _bool(text: str) -> bool:
    return text == "True"


def _mass(row: dict[str, str]) -> float | None:
    """A row's tool mass [kg]; None in the tables of an older cmpx, which had none."""
    text = row.get("tool_mass") or ""
    return float(text) if text else None


def _duration(row: dict[str, str]) -> float | None:
    """A row's movement duration [s]; None in the tables of an older cmpx."""
    text = row.get("duration") or ""
    return float(text) if text else None


def _instance_key(row: dict[str, str]) -> tuple:
    return row["protocol"], row["hole"], _mass(row), _duration(row)


@dataclass
class Previous:
    summary: list[dict[str, str]] = field(default_factory=list)
    epochs: list[dict[str, str]] = field(default_factory=list)
    database: Database | None = None

    @classmethod
    def load(cls, out_dir: Path) -> Previous:
        out_dir = Path(out_dir)
        prev = cls()
        for name, target in (("summary.csv", prev.summary), ("epochs.csv", prev.epochs)):
            path = out_dir / name
            if path.exists():
                with open(path, newline="", encoding="utf-8") as f:
                    target.extend(csv.DictReader(f))
        if (out_dir / "database.npz").exists():
            prev.database = Database.load(out_dir / "database.npz")
        return prev

    def finished(self, protocol: str) -> set[int]:
        return {int(r["hole"]) for r in self.summary if r["protocol"] == protocol}

    def results(self, protocol: str, n_kernels: int, n_dofs: int,
                instance_of=None) -> dict[int, HoleResult]:
        """The finished holes of a protocol, rebuilt from the tables and the database.

        Parameters
        ----------
        instance_of : callable (hole, tool_mass or None, duration or None) -> int, optional
            The run's instance index of a hole of ``task.holes`` at a tool mass
            [kg] and a duration [s] (:meth:`cmpx.learner.Setup.instance_of`);
            default the hole.

        Returns
        -------
        dict of int to HoleResult
            By instance.
        """
        out = {}
        for row in self.summary:
            if row["protocol"] != protocol:
                continue
            hole, mass, duration = int(row["hole"]), _mass(row), _duration(row)
            e_p = [float(r["e_p"]) for r in sorted(
                (r for r in self.epochs if r["protocol"] == protocol and int(r["hole"]) == hole
                 and _mass(r) == mass and _duration(r) == duration),
                key=lambda r: int(r["epoch"]))]
            converged = _bool(row["converged"])
            weights = np.zeros((n_kernels, n_dofs))
            if converged and self.database is not None:
                for k, meta in enumerate(self.database.entry_meta):
                    if (meta.get("hole") == hole and meta.get("protocol") == protocol
                            and (mass is None or meta.get("tool_mass") in (None, mass))
                            and (duration is None or meta.get("duration") in (None, duration))):
                        weights = self.database.w_tau[k].copy()
            instance = hole if instance_of is None else instance_of(hole, mass, duration)
            out[instance] = HoleResult(hole=instance, epochs=int(row["epochs"]),
                                       converged=converged, e_p=e_p, weights=weights,
                                       initial=row["initial"], failed=_bool(row["failed"]),
                                       reason=row["reason"])
        return out

    def kept_epoch_rows(self, columns=EPOCH_COLUMNS) -> list[dict[str, str]]:
        """The epochs.csv rows of finished holes (the rest will be redone), with
        ``columns`` (the run's task's; default the peg-in-hole's)."""
        done = {_instance_key(r) for r in self.summary}
        # a column an older cmpx did not write stays empty
        blank = dict.fromkeys(columns, "")
        return [{**blank, **r} for r in self.epochs
                if _instance_key(r) in done]
