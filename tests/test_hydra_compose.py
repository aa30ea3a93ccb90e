"""cmpx's composition (group choices composed once, values applied to a copy)
against Hydra's compose API composing each command line whole."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

from cmpx.config import CONFIG_MODULE, register
from cmpx.config import hydra_compose as hc

LINES = [
    ("learn", []),
    # values in order (the last seed wins), the group choice among them
    ("learn", ["seed=1", "robot=panda", "seed=2", "learner.e_c=4.5"]),
    ("learn", ["experiment=quick", "learner.max_epochs=3"]),  # a _global_ group file
    ("learn", ["task.holes=[0,3]", "hydra.run.dir=/tmp/x", "hydra.mode=RUN",
               "hydra.job.env_copy=[HOME]"]),
    # override_dirname is made with the settings the overrides give
    ("learn", ["hydra.job.config.override_dirname.exclude_keys=[seed]", "seed=1",
               "learner.forgetting=0.99"]),
    ("learn", ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "seed=1"]),
    ("learn", ["learner={e_c: 3.0}"]),  # a dict on a group's key is a value (Hydra's rule)
    ("learn", ["+learner.extra=1"]),  # composed whole
    ("loo", ["database=fig5", "seed=4"]),
    ("expand", ["database=payload", "task.tool_masses=[0.5,1.5]"]),
    ("rl", ["rl.budget=32", "rl.method=pibb"]),
]

BAD = [
    ("learn", ["learner.nope=1"]),
    ("learn", ["seed=abc"]),
    ("learn", ["robot=1"]),
    ("learn", ["learner.e_c=[1,2]"]),
    ("learn", ["learner.e_c=1", "robot=nope"]),  # the group's error first, as in Hydra
]


def _hydra(command: str, overrides: list[str], hydra_node: bool = True):
    register()
    GlobalHydra.instance().clear()
    with initialize_config_module(CONFIG_MODULE, version_base="1.3", job_name=command):
        return compose(command, overrides=overrides, return_hydra_config=hydra_node)


@pytest.mark.parametrize(("command", "overrides"), LINES, ids=lambda v: str(v))
def test_the_config_is_hydras_for_every_kind_of_command_line(command, overrides):
    ours = hc.compose_hydra(command, overrides).cfg
    again = hc.compose_hydra(command, overrides).cfg  # from what was kept
    theirs = _hydra(command, overrides)
    assert OmegaConf.to_container(ours) == OmegaConf.to_container(theirs)
    assert OmegaConf.to_container(again) == OmegaConf.to_container(theirs)
    app = hc.compose_hydra(command, overrides, hydra_node=False).cfg  # the app's config alone
    assert "hydra" not in app
    assert OmegaConf.to_container(app) == OmegaConf.to_container(_hydra(command, overrides, False))
    # struct as Hydra leaves it: a key no file has is refused on the copy too
    with pytest.raises(Exception, match="nope"):
        ours.learner.nope = 1


@pytest.mark.parametrize(("command", "overrides"), BAD, ids=lambda v: str(v))
def test_a_bad_command_line_raises_hydras_error(command, overrides):
    hc.compose_hydra(command, [])  # the package's groups composed and kept first
    with pytest.raises(Exception) as ours:
        hc.compose_hydra(command, overrides)
    with pytest.raises(Exception) as theirs:
        _hydra(command, overrides)
    assert type(ours.value) is type(theirs.value)
    assert str(ours.value) == str(theirs.value)


def test_a_copy_changed_by_its_caller_changes_no_later_composition():
    first = hc.compose_hydra("learn", ["seed=5"]).cfg
    first.learner.e_c = 123.0
    first.hydra.overrides.task.append("x=1")
    second = hc.compose_hydra("learn", ["seed=5"]).cfg
    assert second.learner.e_c != 123.0
    assert list(second.hydra.overrides.task) == ["seed=5"]


def test_the_runs_directory_is_resolved_per_composition(monkeypatch):
    """``${now:}`` in the default run directory is resolved by each composition
    on its own: a kept one resolved earlier must not hand its time on."""
    ticks = iter(["10-00-00", "10-00-01", "10-00-02", "10-00-03"])
    monkeypatch.setattr("hydra.core.utils.datetime", _Clock(ticks))
    a = str(hc.compose_hydra("learn", ["seed=6"]).cfg.hydra.run.dir)
    b = str(hc.compose_hydra("learn", ["seed=6"]).cfg.hydra.run.dir)
    assert a != b


class _Clock:
    """``datetime.datetime`` whose ``now()`` gives the next of ``ticks``."""

    def __init__(self, ticks):
        self.ticks = ticks

    def now(self):
        tick = next(self.ticks)
        return type("T", (), {"strftime": lambda _self, pattern: tick})()


def test_an_edited_config_is_composed_again(monkeypatch):
    made = []
    now = hc._hydra_compose_now

    def counting(command, overrides):
        made.append((command, tuple(overrides)))
        return now(command, overrides)

    monkeypatch.setattr(hc, "_hydra_compose_now", counting)
    files = hc.configs_signature()
    assert len(files) >= 20 and all(path.endswith(".yaml") for path, _, _ in files)
    hc.compose_hydra("learn", ["seed=7", "experiment=iiwa"])
    kept = len(made)
    hc.compose_hydra("learn", ["seed=8", "experiment=iiwa"])
    assert len(made) == kept  # the same files: the kept composition
    edited = (*files[:-1], (files[-1][0], files[-1][1] + 1, files[-1][2]))
    monkeypatch.setattr(hc, "configs_signature", lambda: edited)
    hc.compose_hydra("learn", ["seed=9", "experiment=iiwa"])
    assert ("learn", ("experiment=iiwa",)) in made[kept:]
