"""cmpx.learner.learn_holes in process, on a reduced task.

Two holes far apart (0, the near tip, and 12, the far tip), a 1 s movement, at
most 4 epochs, one MuJoCo thread. With e_c = 8 the near hole meets e_c at its
2nd epoch (e_p 11.4, then 7.7) and the far one not within the 4, so both ends
of the stop rule (eq 21) are exercised.

Runs are compared bit for bit only where they are one computation: a hole in
a batch against the hole alone, or against a batch that shrank differently, is
(each simulation's arithmetic is its own, see test_simulation's
test_batched_runs_are_bit_identical_to_each_hole_alone), and so is a run whose
stop rule (e_c, stop_at_e_c, max_epochs) differs, for e_c only decides when
to stop.
"""

import dataclasses

import numpy as np
import pytest

from cmpx.analysis.compose import compose_conf
from cmpx.learner import Setup, learn_holes

TASK = ["task.only=[0,12]", "task.t_approach=0.5", "task.t_insert=0.4", "task.t_hold=0.1",
        "nthread=1", "log.mcap=false"]
E_C = 8.0
MAX_EPOCHS = 4
HOLES = [0, 12]


def conf_for(*overrides: str):
    return compose_conf([*TASK, f"learner.e_c={E_C}", f"learner.max_epochs={MAX_EPOCHS}",
                         *overrides])


def with_learner(setup: Setup, **changes) -> Setup:
    """The same set-up (scene, references, friction draw) with other learner settings."""
    conf = dataclasses.replace(setup.conf,
                               learner=dataclasses.replace(setup.conf.learner, **changes))
    return dataclasses.replace(setup, conf=conf)


def zeros(setup: Setup, n: int) -> np.ndarray:
    return np.zeros((n, setup.conf.learner.n_kernels, setup.model.nu))


@pytest.fixture(scope="module")
def setup() -> Setup:
    return Setup.from_conf(conf_for())


@pytest.fixture(scope="module")
def batched(setup):
    """Both holes in one batch from a zero TP, with every report and result kept."""
    reports, done = [], []
    results = learn_holes(setup, HOLES, zeros(setup, 2), "zero", on_epoch=reports.append,
                          on_done=done.append)
    return results, reports, done


@pytest.fixture(scope="module")
def unstopped(setup):
    """Hole 0 alone with e_c out of reach: every epoch up to max_epochs is run."""
    (result,) = learn_holes(with_learner(setup, e_c=1e-9), [0], zeros(setup, 1), "zero")
    return result


def test_epochs_count_to_the_first_e_p_at_or_below_e_c(batched):
    results, _, _ = batched
    assert [r.hole for r in results] == HOLES
    assert [r.converged for r in results] == [True, False]
    for r in results:
        assert not r.failed and r.reason == "" and r.initial == "zero"
        met = [epoch for epoch, e in enumerate(r.e_p, start=1) if e <= E_C]
        if r.converged:
            # the count includes the execution that met e_c, and learning stops there
            assert r.epochs == met[0] == len(r.e_p) == 2
        else:
            assert met == [] and r.epochs == len(r.e_p) == MAX_EPOCHS
        assert r.weights.shape == (25, 7) and np.isfinite(r.weights).all()


def test_e_p_falls_over_the_epochs_from_a_zero_tp(batched, unstopped):
    assert len(unstopped.e_p) == MAX_EPOCHS and not unstopped.converged
    assert np.all(np.diff(unstopped.e_p) < 0)
    assert unstopped.e_p[-1] < 0.5 * unstopped.e_p[0]
    far = batched[0][1]
    assert min(far.e_p[1:]) < 0.85 * far.e_p[0]


def test_a_converged_hole_keeps_the_tp_of_its_converging_epoch(setup, batched):
    near = batched[0][0]
    # the same hole run for exactly 2 epochs without stopping ends with the TP after epoch 2
    (two,) = learn_holes(with_learner(setup, e_c=1e-9, max_epochs=2), [0], zeros(setup, 1),
                         "zero")
    assert two.e_p == near.e_p
    assert np.array_equal(two.weights, near.weights)


def test_stop_at_e_c_false_learns_on_and_keeps_the_tp_of_e_c(setup, batched, unstopped):
    near = batched[0][0]
    # learning on past e_c changes the TP, and the result still holds the one of epoch 2
    reports = []
    on = learn_holes(with_learner(setup, stop_at_e_c=False), HOLES, zeros(setup, 2), "zero",
                     on_epoch=reports.append)
    longer = on[0]
    assert longer.converged and longer.epochs == 2
    assert longer.e_p == unstopped.e_p  # all four executions, the same numbers
    assert np.array_equal(longer.weights, near.weights)
    assert not np.array_equal(unstopped.weights, near.weights)
    # every hole runs to max_epochs; a TP is handed to the database once, at e_c
    assert [list(r.holes) for r in reports] == [HOLES] * MAX_EPOCHS
    assert [sorted(r.learned) for r in reports] == [[], [0], [], []]
    far, stopped_far = on[1], batched[0][1]
    assert far.e_p == stopped_far.e_p and np.array_equal(far.weights, stopped_far.weights)


def test_batched_equals_alone_bit_for_bit(setup, batched):
    results, _, _ = batched
    for r in results:
        (alone,) = learn_holes(setup, [r.hole], zeros(setup, 1), "zero")
        assert alone.e_p == r.e_p
        assert alone.epochs == r.epochs and alone.converged == r.converged
        assert np.array_equal(alone.weights, r.weights)


def test_same_seed_same_numbers_another_seed_other_numbers(batched):
    near = batched[0][0]
    again = Setup.from_conf(conf_for())
    (same,) = learn_holes(again, [0], zeros(again, 1), "zero")
    assert same.e_p == near.e_p and np.array_equal(same.weights, near.weights)

    other = Setup.from_conf(conf_for("seed=1"))
    (draw,) = learn_holes(other, [0], zeros(other, 1), "zero")
    n = min(len(draw.e_p), len(near.e_p))
    a, b = np.array(draw.e_p[:n]), np.array(near.e_p[:n])
    assert np.all(a != b)
    assert np.abs(a - b).max() < 0.1 * b.max()  # other noise and friction, the same task


def test_the_batch_shrinks_as_holes_finish(batched):
    results, reports, done = batched
    assert [list(r.holes) for r in reports] == [HOLES, HOLES, [12], [12]]
    assert [list(r.epochs) for r in reports] == [[1, 1], [2, 2], [3], [4]]
    assert [list(r.converged) for r in reports] == [[False, False], [True, False], [False],
                                                    [False]]
    assert [sorted(r.learned) for r in reports] == [[], [0], [], []]
    assert np.array_equal(reports[1].learned[0], results[0].weights)
    for report in reports:
        assert report.execution.e_p.shape == (len(report.holes),)
    assert reports[0].execution.e_p.tolist() == [r.e_p[0] for r in results]
    # each result is handed over as soon as its hole is finished
    assert [r.hole for r in done] == HOLES
    assert all(d is r for d, r in zip(done, results, strict=True))


def test_a_learned_tp_as_initial_lowers_the_first_error(setup, batched):
    near = batched[0][0]
    initial = near.weights[None].copy()
    (warm,) = learn_holes(setup, [0], initial, "given")
    assert np.array_equal(initial[0], near.weights)  # the caller's array is not modified
    assert warm.initial == "given"
    assert warm.e_p[0] < 0.8 * near.e_p[0]
    assert warm.converged and warm.epochs == 1


def test_the_robust_law_starts_each_epoch_from_the_filtered_tp(setup, unstopped):
    # The paper's law has no filter; the robust one filters the TP after every epoch
    # and nothing else: its first epoch is the paper's, its TP that epoch's filtered.
    assert setup.q_filter() is None
    robust = with_learner(setup, q_filter_cutoff=14.6, q_filter_order=2)
    q_filter = robust.q_filter()
    assert q_filter.features.shape == (robust.reference.n_steps, 25)
    one = with_learner(setup, e_c=1e-9, max_epochs=1)
    (paper,) = learn_holes(one, [0], zeros(setup, 1), "zero")
    (filtered,) = learn_holes(with_learner(robust, e_c=1e-9, max_epochs=1), [0],
                              zeros(setup, 1), "zero")
    assert filtered.e_p == paper.e_p == unstopped.e_p[:1]
    # the learner's own call on the same TP (a batch of one): one computation
    np.testing.assert_array_equal(filtered.weights, q_filter.apply(paper.weights[None])[0])
    assert np.abs(filtered.weights - paper.weights).max() > 1e-6  # the filter did something


def test_last_weights_are_the_tp_a_further_epoch_starts_from():
    # Noiseless, so that an epoch depends only on the TP it starts from (P is reset).
    quiet = Setup.from_conf(conf_for("noise.position_std=0", "noise.velocity_std=0",
                                     "learner.stop_at_e_c=false", "learner.max_epochs=3"))
    (three,) = learn_holes(quiet, [0], zeros(quiet, 1), "zero")
    (two,) = learn_holes(with_learner(quiet, max_epochs=2), [0], zeros(quiet, 1), "zero")
    (more,) = learn_holes(with_learner(quiet, max_epochs=1), [0], two.last_weights[None], "two")
    assert three.epochs == 2 and three.converged  # e_c met at epoch 2, learning went on
    assert more.e_p == three.e_p[2:]
    np.testing.assert_array_equal(more.last_weights, three.last_weights)
    np.testing.assert_array_equal(three.weights, two.last_weights)  # the TP of e_c
    assert np.abs(three.last_weights - three.weights).max() > 1e-6
