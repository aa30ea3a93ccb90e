"""task.order's policies for protocol (c): spanning, random (seeded), uncertainty
(the largest GP predictive standard deviation next), an explicit list. The
learner is replaced by a smooth map from the hole to its TP: only the order is
under test here."""

import numpy as np
import pytest

from cmpx.learner import HoleResult

BASE = ["task.t_approach=0.5", "task.t_insert=0.4", "task.t_hold=0.1", "log.mcap=false",
        "learner.n_kernels=5"]


def setup_for(*overrides):
    from cmpx.analysis.compose import compose_conf
    from cmpx.learner import Setup

    return Setup.from_conf(compose_conf([*BASE, *overrides]))


def tp(xy) -> np.ndarray:
    """The TP (N, M) the stand-in learner gives at a hole (x, y) [m]: smooth in both."""
    return np.full((5, 7), np.sin(20 * xy[0]) + np.cos(20 * xy[1]))


@pytest.fixture
def smooth_learner(monkeypatch):
    """learn_holes replaced: each hole converges in one epoch with the TP :func:`tp`."""
    from cmpx import protocols

    def learn_holes(setup, holes, initial, name, **kw):
        return [HoleResult(h, 1, True, [0.0], tp(setup.holes[h]), name) for h in holes]

    monkeypatch.setattr(protocols, "learn_holes", learn_holes)


@pytest.mark.slow
def test_random_order_is_a_seeded_permutation():
    from cmpx.protocols import expansion_order

    a = expansion_order(setup_for("task.order=random"))
    assert sorted(a) == list(range(13))
    assert expansion_order(setup_for("task.order=random")) == a
    assert expansion_order(setup_for("task.order=random", "seed=1")) != a
    assert expansion_order(setup_for("task.order=spanning")) == expansion_order(setup_for())


@pytest.mark.slow
def test_uncertainty_picks_the_largest_gp_std_of_the_holes_left(smooth_learner):
    from cmpx import protocols
    from cmpx.database.generalize import GPRGeneralizer

    setup = setup_for("task.order=uncertainty", "database.gpr_restarts=0")
    results, db = protocols.expand(setup, protocols.NullRecorder())
    order = [r.hole for r in results]
    spanning = protocols.expansion_order(setup)
    assert sorted(order) == list(range(13)) and order != spanning
    # an empty database knows nothing, and one entry gives a zero std everywhere:
    # the spanning order's first two
    assert order[:2] == spanning[:2]
    assert [m["hole"] for m in db.entry_meta] == order
    for j in range(2, 12):
        gp = GPRGeneralizer(n_restarts_optimizer=0)
        gp.fit(db.queries[:j], db.flat_weights()[1][:j])
        left = order[j:]
        _, std = gp.predict(setup.queries[left], return_std=True)
        score = std.mean(axis=1)
        # a maximiser (to rounding: ties go to the spanning order)
        assert score[0] >= score.max() - 1e-9, (j, left, score)


@pytest.mark.parametrize("order", ["bogus", "[1.5]"])
def test_a_bad_order_is_a_config_error_naming_the_key(order):
    from cmpx.analysis.compose import OverrideError, compose_conf

    with pytest.raises(OverrideError, match="task.order"):
        compose_conf([f"task.order={order}"])
