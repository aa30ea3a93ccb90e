"""Every registered robot (configs/robot/*.yaml) through protocols (a), (b) and (c)
on a reduced task, called in process, and the LWR-4 kept out of the shared code."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from cmpx.sim.robots import registered

ROOT = Path(__file__).resolve().parents[1]
# Three holes (near tip, centre, far tip), a 1 s movement, 5 epochs; e_c (e_p summed
# over 1001 steps) that both arms meet within them from a zero TP.
REDUCED = ["task.only=[0,6,12]", "task.t_approach=0.5", "task.t_insert=0.4", "task.t_hold=0.1",
           "learner.max_epochs=5", "learner.e_c=12.0", "database.gpr_restarts=0", "nthread=1",
           "log.mcap=false"]


@pytest.mark.parametrize("robot", registered())
def test_learn_loo_and_expand_on_every_robot(robot):
    from cmpx import protocols
    from cmpx.analysis.compose import compose_conf
    from cmpx.learner import Setup

    setup = Setup.from_conf(compose_conf([f"robot={robot}", *REDUCED]))
    assert setup.conf.robot.name == robot
    learned, db = protocols.learn(setup, protocols.NullRecorder())
    assert [r.hole for r in learned] == [0, 6, 12]
    assert all(r.converged for r in learned), [r.epochs for r in learned]
    assert max(r.epochs for r in learned) > 1  # something was learned
    assert all(r.e_p[-1] < r.e_p[0] for r in learned if r.epochs > 1)
    assert len(db) == 3
    left_out = protocols.loo(setup, protocols.NullRecorder(), db)
    assert all(r.converged for r in left_out)
    # at the centre hole, interpolated between the other two, the estimate of their
    # TPs starts closer than a zero TP
    assert left_out[1].hole == 6 and left_out[1].e_p[0] < learned[1].e_p[0]
    expanded, db_c = protocols.expand(setup, protocols.NullRecorder())
    assert all(r.converged for r in expanded) and len(db_c) == 3
    assert db_c.w_tau.shape == (3, setup.conf.learner.n_kernels, setup.model.nu)
    assert np.all(np.isfinite(db_c.w_tau))


def test_shared_code_does_not_name_a_robot():
    shared = ["cmpx/control", "cmpx/learner.py", "cmpx/execution.py", "cmpx/native",
              "cmpx/protocols.py", "cmpx/commands/protocols.py", "cmpx/sim/batch.py",
              "cmpx/sim/scene.py"]
    pattern = re.compile(r"lwr-?4|kuka|panda|franka", re.I)
    for part in shared:
        path = ROOT / part
        for f in ([path] if path.is_file() else sorted(path.rglob("*.[pc]*"))):
            if f.suffix in (".py", ".c"):
                hits = [line for line in f.read_text().splitlines() if pattern.search(line)]
                assert not hits, (f, hits)
