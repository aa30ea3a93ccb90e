"""The runs of ``experiments/generalization.py``: each one's name and ``cmpx`` arguments.

The payload (holes x ``task.tool_masses``): protocol (a) at three masses and
protocol (b) from its database with each generalizer; a seed database at the
outer masses expanded at the middle one; protocol (c) at the default mass
under each ``task.order`` policy and in random orders. The duration (holes x
``task.durations``): the same leave-one-out and seeded expansion. The sweep:
``learn`` and ``loo`` learning on past e_c (``learner.stop_at_e_c=false``)
for SWEEP_EPOCHS epochs, at the three masses and at the default one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

MASSES = "[0.5,1.5,2.5]"
SEED_MASSES, NEW_MASS = "[0.5,2.5]", "[1.5]"
N_RANDOM, ORDER_SEED = 5, 2026
DURATIONS = "[3.0,4.0,5.0]"
SEED_DURATIONS, NEW_DURATION = "[3.0,5.0]", "[4.0]"
#: Epochs every instance runs; enough that each curve meets 0.5 x e_c (checked, reported).
SWEEP_EPOCHS = 20
GENERALIZERS = ("gpr", "lwr", "mean")
#: (task label, run prefix, its task.tool_masses override or None).
SWEEP_TASKS = (("payload", "sweep", MASSES), ("one mass", "sweep1", None))


def runs(out: Path) -> list[tuple[str, list[str]]]:
    """The (name, cmpx arguments) of every run, in order."""
    r = out / "runs"
    common = ["nthread=1", "log.mcap=false"]
    steps = [("learn", ["learn", f"task.tool_masses={MASSES}"])]
    steps += [(f"loo_{g}", ["loo", f"task.tool_masses={MASSES}", f"database.generalizer={g}",
                            f"database.path={r / 'learn' / 'database.npz'}"])
              for g in ("gpr", "lwr", "mean")]
    steps.append(("seed", ["learn", f"task.tool_masses={SEED_MASSES}"]))
    steps += [(f"expand_{g}", ["expand", f"task.tool_masses={NEW_MASS}",
                               f"database.generalizer={g}",
                               f"database.path={r / 'seed' / 'database.npz'}"])
              for g in ("gpr", "mean")]
    # protocol (c) from an empty database at the default mass, under each order policy;
    # the random orders are explicit lists, so that the seed (friction, noise) stays
    steps += [(f"order_{policy}", ["expand", f"task.order={policy}"])
              for policy in ("spanning", "uncertainty")]
    steps += [(f"order_random{k}", ["expand", f"task.order={random_order(k)}"])
              for k in range(N_RANDOM)]
    steps += sweep_steps(r)
    return [(name, [*args, *common, f"hydra.run.dir={r / name}"]) for name, args in steps]


def random_order(k: int) -> str:
    """The k-th random learning order of the 13 holes, as a task.order list."""
    order = np.random.default_rng([ORDER_SEED, k]).permutation(13)
    return "[" + ",".join(str(int(i)) for i in order) + "]"


def duration_runs(out: Path) -> list[tuple[str, list[str]]]:
    """The (name, cmpx arguments) of every duration run, in order: learn, loo with
    each generalizer, the seed database and its expansion at the middle duration."""
    r = out / "runs"
    common = ["nthread=1", "log.mcap=false"]
    steps = [("dur_learn", ["learn", f"task.durations={DURATIONS}"])]
    steps += [(f"dur_loo_{g}", ["loo", f"task.durations={DURATIONS}",
                                f"database.generalizer={g}",
                                f"database.path={r / 'dur_learn' / 'database.npz'}"])
              for g in ("gpr", "lwr", "mean")]
    steps.append(("dur_seed", ["learn", f"task.durations={SEED_DURATIONS}"]))
    steps += [(f"dur_expand_{g}", ["expand", f"task.durations={NEW_DURATION}",
                                   f"database.generalizer={g}",
                                   f"database.path={r / 'dur_seed' / 'database.npz'}"])
              for g in ("gpr", "mean")]
    return [(name, [*args, *common, f"hydra.run.dir={r / name}"]) for name, args in steps]



def sweep_steps(r: Path) -> list[tuple[str, list[str]]]:
    """The (name, cmpx arguments) of the runs that learn past e_c, under ``r``."""
    past = ["learner.stop_at_e_c=false", f"learner.max_epochs={SWEEP_EPOCHS}"]
    steps = []
    for _, prefix, masses in SWEEP_TASKS:
        task = [] if masses is None else [f"task.tool_masses={masses}"]
        steps.append((f"{prefix}_learn", ["learn", *task, *past]))
        steps += [(f"{prefix}_loo_{g}", ["loo", *task, *past, f"database.generalizer={g}",
                                         f"database.path={r / f'{prefix}_learn' / 'database.npz'}"])
                  for g in GENERALIZERS]
    return steps


def sweep_runs(out: Path, prefix: str) -> list[tuple[str, str, str]]:
    """(run name, protocol, initial TP) of one task's runs past e_c."""
    return [(f"{prefix}_learn", "learn", "zero"),
            *[(f"{prefix}_loo_{g}", "loo", g) for g in GENERALIZERS]]
