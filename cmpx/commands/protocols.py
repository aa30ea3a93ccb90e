"""``cmpx learn``, ``cmpx loo``, ``cmpx expand``: run a protocol, write its files,
print its table."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cmpx.config import CmpxConf
from cmpx.learner import HoleResult
from cmpx.output.rows import Instances


def learn(conf: CmpxConf, out_dir: Path) -> None:
    _run("learn", conf, out_dir)


def loo(conf: CmpxConf, out_dir: Path) -> None:
    _run("loo", conf, out_dir)


def expand(conf: CmpxConf, out_dir: Path) -> None:
    _run("expand", conf, out_dir)


def _run(protocol: str, conf: CmpxConf, out_dir: Path) -> None:
    """Run a protocol into ``out_dir`` (:func:`cmpx.api.run`) and print its tables."""
    from cmpx import api

    done = api.run(protocol, conf=conf, out_dir=out_dir)
    for name, results in done.results.items():
        print(format_table(name, results, conf, done.instances))
    wall, logging_seconds = done.info["wall"], done.info["logging"]
    share = logging_seconds / wall if wall > 0 else 0.0
    print(f"wall time {wall:.1f} s (MCAP logging {logging_seconds:.1f} s, "
          f"{100 * share:.0f}%); outputs in {out_dir}")
    failed = [r for rs in done.results.values() for r in rs if r.failed]
    if failed:
        raise RuntimeError(f"{len(failed)} simulation(s) diverged (hole "
                           f"{', '.join(str(r.hole) for r in failed)}): {failed[0].reason}; "
                           "the others' results are in the run directory")


def format_table(protocol: str, results: list[HoleResult], conf: CmpxConf,
                 instances: Instances | None = None) -> str:
    """Epochs per hole and their mean +- standard error, as the paper's Fig. 5 reports
    (with each instance's tool mass and duration when the task has several).

    Parameters
    ----------
    instances : cmpx.output.rows.Instances, optional
        The run's task instances (a :class:`cmpx.learner.Setup` will do too);
        without them a result's ``hole`` is taken as the index into ``task.holes``.
    """
    setup = instances
    several = setup is not None and len(set(setup.tool_mass)) > 1
    timed = setup is not None and len(set(setup.duration)) > 1
    epochs = np.array([r.epochs for r in results], dtype=float)
    n = len(epochs)
    sem = epochs.std(ddof=1) / np.sqrt(n) if n > 1 else 0.0
    lines = [f"protocol {protocol} (seed {conf.seed}, e_c {conf.learner.e_c:g}): "
             f"{epochs.mean():.2f} +- {sem:.2f} epochs over {n} {conf.task.instance_noun}s, "
             f"{sum(r.converged for r in results)}/{n} converged",
             "  hole" + "".join(f"{name:>8}" for name in conf.task.position_names)
             + ("  mass kg" if several else "")
             + ("  dur s" if timed else "")
             + "  epochs  converged  initial   e_p first -> last"]
    for r in results:
        h = r.hole if setup is None else int(setup.hole_of[r.hole])
        where = "".join(f"  {v:6.3f}" for v in conf.task.positions[h])
        mass = f"  {setup.tool_mass[r.hole]:7.2f}" if several else ""
        mass += f"  {setup.duration[r.hole]:5.2f}" if timed else ""
        lines.append(f"  {h:4d}{where}{mass}  "
                     f"{r.epochs:6d}  {'yes' if r.converged else 'NO':>9}  {r.initial:<7}  "
                     f"{r.e_p[0]:8.2f} -> {r.e_p[-1]:.2f}")
    return "\n".join(lines)
