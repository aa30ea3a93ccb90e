"""The Panda's friction: the published sigmoid against the model's Coulomb friction loss.

Gaz et al. (RA-L 2019) fit each joint's friction with a sigmoid in the joint
velocity; MuJoCo has no such passive force, so cmpx/sim/panda.py models it with
MuJoCo's Coulomb friction loss at the sigmoid's level (phi_1 / 2 per joint).
This script measures what that simplification changes in protocol (a): it learns
every hole of ``experiment=panda`` (never stopping, 8 epochs) three times,

* ``coulomb``: the model as it is (friction loss phi_1 / 2),
* ``sigmoid``: no friction loss, the sigmoid applied as a joint torque at every
  step instead (``qfrc_applied`` from the current joint velocity),
* ``none``: no friction at all (the scale of the effect),

all with the numpy loop (a stepping hook rules out the native one) and without the
per-seed friction spread (the sigmoid has none), and writes per variant the
epochs e_c gives and the mean e_p per epoch:

    python experiments/panda_friction.py --out results/panda/friction
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from cmpx import protocols
from cmpx.analysis.compose import compose_conf
from cmpx.convergence import epochs_to_threshold
from cmpx.learner import Setup
from cmpx.sim.batch import SceneBatch
from cmpx.sim.panda import sigmoid_friction

EPOCHS = 8
BASE = ["experiment=panda", "engine=numpy", "noise.friction_spread=0", "log.mcap=false",
        "learner.stop_at_e_c=false", f"learner.max_epochs={EPOCHS}"]
VARIANTS = {"coulomb": [], "sigmoid": ["robot.frictionloss=0"], "none": ["robot.frictionloss=0"]}


class SigmoidFrictionBatch(SceneBatch):
    """The scene batch with the sigmoid's torque applied at every step."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._applied = self.batch.bind("qfrc_applied")

    def step(self, tau):
        self._applied[...] = -sigmoid_friction(self.qvel)
        super().step(tau)


class SigmoidSetup(Setup):
    def scene_batch(self, holes):
        return SigmoidFrictionBatch(self.model, self.holes[holes], nthread=self.nthread,
                                    frictionloss=np.zeros((len(holes), self.model.nv)))


def run(name: str) -> tuple[np.ndarray, float]:
    """The e_p curves (holes, epochs) of one variant, and its e_c."""
    conf = compose_conf([*BASE, *VARIANTS[name]])
    setup = (SigmoidSetup if name == "sigmoid" else Setup).from_conf(conf)
    results, _ = protocols.learn(setup, protocols.NullRecorder())
    if any(r.failed for r in results):
        raise RuntimeError(f"{name}: a simulation failed")
    return np.array([r.e_p for r in results]), conf.learner.e_c


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results/panda/friction"))
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = ["variant,mean_epochs,se_epochs,not_converged," +
            ",".join(f"e_p_mean_{k + 1}" for k in range(EPOCHS))]
    for name in VARIANTS:
        curves, e_c = run(name)
        counts, converged = epochs_to_threshold(curves, e_c)
        counts = np.asarray(counts, dtype=float)
        se = counts.std(ddof=1) / np.sqrt(len(counts)) if len(counts) > 1 else 0.0
        means = curves.mean(axis=0)
        rows.append(f"{name},{counts.mean():.4f},{se:.4f},{int((~np.asarray(converged)).sum())},"
                    + ",".join(f"{v:.4f}" for v in means))
        print(f"{name:8s} epochs {counts.mean():.2f} +- {se:.2f}  e_p mean per epoch "
              + " ".join(f"{v:.2f}" for v in means), flush=True)
    (args.out / "friction.csv").write_text("\n".join(rows) + "\n")
    print(f"wrote {args.out / 'friction.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
