"""cmpx.analysis: the one epoch-count rule, learning past e_c
(learner.stop_at_e_c=false) on a reduced task, composing a config, the e_c
calibration."""

import numpy as np
import pytest

from cmpx.analysis.calibration import calibrate
from cmpx.analysis.compose import OverrideError, compose_conf
from cmpx.convergence import epochs_to_threshold
from cmpx.learner import Setup, learn_holes

# Hole 0 alone, a 1 s movement, at most 4 epochs: with e_c = 8 it meets e_c at
# its 2nd epoch (e_p ~11.4, then ~7.7).
TASK = ["task.only=[0]", "task.t_approach=0.5", "task.t_insert=0.4", "task.t_hold=0.1",
        "nthread=1", "log.mcap=false", "learner.e_c=8.0", "learner.max_epochs=4"]


def test_first_epoch_at_or_below_e_c():
    curves = np.array([[30.0, 20.0, 10.0], [30.0, 25.0, 24.0], [10.0, np.nan, np.nan],
                       [30.0, 23.0, 40.0]])
    epochs, converged = epochs_to_threshold(curves, 23.0)
    assert epochs.tolist() == [2, 3, 1, 2]  # e_p == e_c counts; later rises do not matter
    assert converged.tolist() == [True, False, True, True]


def test_a_curve_that_never_meets_e_c_counts_its_epochs():
    epochs, converged = epochs_to_threshold([50.0, 40.0, 30.0, np.nan, 5.0][:3], 1.0)
    assert epochs.shape == () and int(epochs) == 3 and not converged
    # NaN (an epoch not run or a failed simulation) never meets e_c
    epochs, converged = epochs_to_threshold([[np.nan, np.nan]], 1e9)
    assert epochs.tolist() == [2] and converged.tolist() == [False]


def test_no_epoch_is_an_error():
    with pytest.raises(ValueError, match="E >= 1"):
        epochs_to_threshold(np.zeros((2, 0)), 1.0)


@pytest.fixture(scope="module")
def setup() -> Setup:
    return Setup.from_conf(compose_conf(TASK))


def _learn(setup, **learner):
    import dataclasses

    conf = dataclasses.replace(setup.conf,
                               learner=dataclasses.replace(setup.conf.learner, **learner))
    reports = []
    (result,) = learn_holes(dataclasses.replace(setup, conf=conf), [0],
                            np.zeros((1, conf.learner.n_kernels, setup.model.nu)), "zero",
                            on_epoch=reports.append)
    return result, reports


@pytest.fixture(scope="module")
def stopped(setup):
    return _learn(setup)


@pytest.fixture(scope="module")
def unstopped(setup):
    return _learn(setup, stop_at_e_c=False)


def test_stop_at_e_c_false_learns_every_epoch_and_counts_to_the_first(stopped, unstopped):
    first, first_reports = stopped
    result, reports = unstopped
    assert first.converged and first.epochs == 2 and len(first.e_p) == 2
    assert [int(r.epochs[0]) for r in first_reports] == [1, 2]
    # all max_epochs recorded, reported and in the result ...
    assert [int(r.epochs[0]) for r in reports] == [1, 2, 3, 4]
    assert len(result.e_p) == 4
    # ... the same numbers up to the stop ...
    assert result.e_p[:2] == first.e_p
    # ... and the epochs still counted to the first e_p <= e_c, with that epoch's TP
    assert result.converged and result.epochs == 2
    assert int(epochs_to_threshold(result.e_p, 8.0)[0]) == 2
    assert np.array_equal(result.weights, first.weights)
    assert [bool(r.converged[0]) for r in reports] == [False, True, False, False]
    assert list(reports[1].learned) == [0] and all(not r.learned for r in reports[2:])


def test_never_converged_counts_max_epochs(setup, unstopped):
    result, _ = _learn(setup, e_c=1e-9)
    assert not result.converged and result.epochs == 4 and len(result.e_p) == 4
    assert result.e_p == unstopped[0].e_p  # e_c only decides when to stop


def test_compose_conf_applies_overrides_and_names_a_bad_key():
    conf = compose_conf(["learner.stop_at_e_c=false", "learner.max_epochs=7"])
    assert conf.learner.stop_at_e_c is False and conf.learner.max_epochs == 7
    with pytest.raises(OverrideError) as info:
        compose_conf(["learner.no_such_key=1"])
    assert "no_such_key" in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(OverrideError, match="max_epochs"):
        compose_conf(["learner.max_epochs=zero"])


def test_calibrate_brackets_the_target_mean():
    # hole k's e_p falls by 1 per epoch from 9 + offset_k: at e_c in [6, 7) the
    # holes need 4, 5, 5, 6 epochs, mean 5
    curves = np.arange(9.0, 1.0, -1.0)[None, :] + np.array([0, 1, 1, 2])[:, None]
    e_c, mean, lo, hi = calibrate(curves, target=5.0)
    assert (lo, hi) == (6.0, 7.0) and e_c == 6.5 and mean == 5.0
    assert epochs_to_threshold(curves, e_c)[0].tolist() == [4, 5, 5, 6]
    # the largest mean: e_c just above the smallest e_p, where only hole 0 meets
    # it (at epoch 8) and the others count E = 8, the learner's convention (not E + 1)
    e_c, mean, lo, hi = calibrate(curves, target=50.0)
    assert lo == 2.0 and mean == 8.0


def test_per_hole_learning_gains_equal_separate_runs(setup):
    # one batch, the same hole at two beta_t (the stability grid's use), against
    # one run at each gain set in the config: the same numbers bit for bit, for
    # they are one computation (per-simulation gains are each simulation's own
    # values, and the batch does not enter a simulation's arithmetic: see
    # test_simulation's test_batched_runs_are_bit_identical_to_each_hole_alone)
    import dataclasses

    from cmpx.execution import LearningGains

    conf = dataclasses.replace(setup.conf, learner=dataclasses.replace(
        setup.conf.learner, stop_at_e_c=False, max_epochs=2))
    both = dataclasses.replace(setup, conf=conf)
    zeros = np.zeros((2, conf.learner.n_kernels, setup.model.nu))
    gains = LearningGains(np.array([[20.0], [20.0]]), np.array([[20.0], [5.0]]))
    together = learn_holes(both, [0, 0], zeros, "zero", learning=gains)
    for result, beta in zip(together, (20.0, 5.0), strict=True):
        alone = dataclasses.replace(both, learning=LearningGains(20.0, beta))
        (ref,) = learn_holes(alone, [0], zeros[:1], "zero")
        assert result.e_p == ref.e_p and np.array_equal(result.weights, ref.weights)
    assert together[0].e_p != together[1].e_p  # the gains did reach the simulations
