"""CPU time of ``log.scene`` (``/tf`` and ``/scene`` in ``run.mcap``) for a finished run.

Reads a protocol run's ``run.mcap``, rebuilds its executions batch by batch
(the holes that share an epoch ran together, as ``cmpx learn`` batches them)
and writes them again into a scratch MCAP file twice, without and with the
scene (``McapLog(..., scene=...)``), timing ``write_execution`` in CPU
seconds of this process (``time.process_time``), so other jobs on the machine
do not count (the wall-clock time is printed too); the two are alternated
``--repeats`` times and the fastest of each counts. Prints both, the
difference, and the difference as a share of the run's CPU time when given
(``--run-cpu``, e.g. the user + sys seconds ``/usr/bin/time`` reported for
the run).

Usage::

    python experiments/foxglove_cost.py RUN_DIR [--run-cpu SECONDS] [--repeats 3]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from cmpx.execution import LOG_FIELDS
from cmpx.output.mcap_log import McapLog, read_log
from cmpx.render.source import run_config
from cmpx.sim.scene import compile_scene

#: Which logged field fills which execution log (the inverse of the writer's map).
_FROM = {"q": ("/joint_state", "position"), "q_dot": ("/joint_state", "velocity"),
         "tau_u": ("/torque", "commanded"), "tau_f": ("/torque", "feedforward"),
         "p_d": ("/task_space", "desired"), "p": ("/task_space", "actual"),
         "e": ("/task_space", "error"), "e_rot": ("/task_space", "orientation_error"),
         "contact_force": ("/contact", "force"), "depth": ("/contact", "depth"),
         "t": ("/joint_state", "t")}


def executions(log: dict) -> list[tuple[np.ndarray, np.ndarray, dict, list, float]]:
    """The run's executions as ``write_execution``'s arguments, one per epoch's batch."""
    js = log["/joint_state"]
    out = []
    for epoch in np.unique(js["epoch"]):
        holes = np.unique(js["hole"][js["epoch"] == epoch])
        ex = {}
        for key, (topic, field) in _FROM.items():
            rec = log[topic]
            rows = [rec[field][(rec["hole"] == h) & (rec["epoch"] == epoch)] for h in holes]
            ex[key] = np.stack(rows)
        assert set(ex) == set(LOG_FIELDS)
        summaries = [{"hole": int(h), "epoch": int(epoch)} for h in holes]
        out.append((holes, np.full(len(holes), epoch), ex, summaries,
                    float(ex["t"][0, -1]) + 1e-3))
    return out


def seconds(batches, scene, holes_xy) -> tuple[float, float]:
    """The CPU and the wall-clock time of writing every execution once."""
    with tempfile.TemporaryDirectory() as tmp:
        mcap = McapLog(Path(tmp) / "run.mcap", scene=scene, holes=holes_xy)
        start, wall = time.process_time(), time.perf_counter()
        for args in batches:
            mcap.write_execution(*args)
        mcap.close()
        return time.process_time() - start, time.perf_counter() - wall


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="a learn, loo or expand run directory")
    ap.add_argument("--run-cpu", type=float, default=None,
                    help="the run's own CPU seconds, for the share")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    conf = run_config(args.run / ".hydra" / "config.yaml")
    batches = executions(read_log(args.run / "run.mcap", scene=False))
    scene = compile_scene(conf.robot, conf.task, start_keyframe=False)
    # Alternated, the fastest of each counts: other jobs on the machine slow both alike.
    off = on = (np.inf, np.inf)
    for _ in range(args.repeats):
        off = min(off, seconds(batches, None, conf.task.holes))
        on = min(on, seconds(batches, scene, conf.task.holes))
    steps = sum(b[2]["t"].shape[1] for b in batches)
    sims = sum(b[2]["t"].size for b in batches)
    print(f"{len(batches)} executions, {sims} simulation-steps logged ({steps} /tf messages): "
          f"writing without the scene {off[0]:.2f} s CPU ({off[1]:.2f} s wall), with it "
          f"{on[0]:.2f} s ({on[1]:.2f} s); log.scene costs {on[0] - off[0]:.2f} s CPU"
          + (f" = {100 * (on[0] - off[0]) / args.run_cpu:.1f} % of the run's "
             f"{args.run_cpu:.1f} s" if args.run_cpu else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
