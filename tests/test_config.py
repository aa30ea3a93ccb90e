"""The configuration: values only in the YAML, the schema typed and value-free."""

import dataclasses
import typing

import pytest
from hydra import compose, initialize_config_module
from omegaconf import MISSING, OmegaConf

from cmpx.config import (
    CONFIG_MODULE,
    CmpxConf,
    ConfigError,
    default_conf,
    register,
    to_conf,
    validate,
)
from cmpx.order import spanning_order


@pytest.fixture(scope="module")
def composed():
    register()
    with initialize_config_module(CONFIG_MODULE, version_base="1.3"):
        confs = {cmd: to_conf(compose(cmd)) for cmd in ("learn", "loo", "expand", "stability")}
    return confs


def _fields(cls, prefix=""):
    """Every field of a schema dataclass and of the dataclasses it nests (the task
    section: the dataclass the default task declares)."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        yield f"{prefix}{f.name}", f
        nested = type(default_conf().task) if cls is CmpxConf and f.name == "task" \
            else hints[f.name]
        if dataclasses.is_dataclass(nested):
            yield from _fields(nested, f"{prefix}{f.name}.")


def test_the_schema_states_no_value():
    fields = dict(_fields(CmpxConf))
    assert len(fields) > 80  # every key of every section, nested ones included
    given = [key for key, f in fields.items()
             if f.default is not MISSING or f.default_factory is not dataclasses.MISSING]
    assert given == []
    # ... and the YAML gives every one
    assert {key for key in fields} == {key for key in _keys(dataclasses.asdict(default_conf()))}


def _keys(tree, prefix=""):
    for key, value in tree.items():
        yield f"{prefix}{key}"
        if isinstance(value, dict):
            yield from _keys(value, f"{prefix}{key}.")


def test_default_conf_is_the_composed_yaml(composed):
    conf = default_conf()
    assert conf == composed["learn"]
    assert composed["loo"] == composed["expand"] == composed["stability"] == conf
    conf.task.holes[0][0] = 9.0  # each call returns its own copy
    assert default_conf().task.holes[0][0] == 0.45
    quick = default_conf(["experiment=quick"])
    assert quick.task.only == [0, 6, 12] and quick.learner.max_epochs == 5


def test_holes_are_the_papers_diamond():
    holes = default_conf().task.holes
    assert len(holes) == 13
    grid = {(round((x - 0.55) / 0.05), round(y / 0.05)) for x, y in holes}
    assert grid == {(i, j) for i in range(-2, 3) for j in range(-2, 3) if abs(i) + abs(j) <= 2}
    # row by row in x, then y: 0 the near tip, 6 the centre, 12 the far tip
    assert holes == sorted(holes)
    assert holes[0] == [0.45, 0.0] and holes[6] == [0.55, 0.0] and holes[12] == [0.65, 0.0]


def test_default_order_starts_with_the_tips_and_covers_every_hole():
    holes = default_conf().task.holes
    order = spanning_order(holes)
    assert sorted(order) == list(range(13))
    tips = {tuple(holes[k]) for k in order[:4]}
    assert tips == {(0.45, 0.0), (0.55, 0.1), (0.65, 0.0), (0.55, -0.1)}
    assert holes[order[4]] == [0.55, 0.0]  # then the centre
    # every later hole lies inside the hull of the first four: interpolation
    assert order == [0, 8, 12, 4, 6, 1, 3, 9, 11, 2, 5, 7, 10]


def test_spanning_order_of_any_layout():
    line = [[0.5, 0.0], [0.6, 0.0], [0.4, 0.0], [0.45, 0.0]]
    order = spanning_order(line)
    # min x, then max y (all equal: the first), then max x
    assert order[:3] == [2, 0, 1]
    assert sorted(order) == [0, 1, 2, 3]


def test_a_value_left_out_is_named():
    plain = dataclasses.asdict(default_conf())
    del plain["learner"]["alpha_t"]
    with pytest.raises(ConfigError, match=r"^learner\.alpha_t: has no value"):
        to_conf(OmegaConf.create(plain))
    del plain["task"]["dmp"]["alpha_s"]
    with pytest.raises(ConfigError, match=r"^learner\.alpha_t: "):  # the first one
        to_conf(OmegaConf.create(plain))


def test_validation_names_nested_keys():
    conf = default_conf()
    conf.task.dmp.alpha_s = -1.0
    with pytest.raises(ConfigError, match=r"^task\.dmp\.alpha_s: must be > 0"):
        validate(conf)


def test_default_conf_inside_a_hydra_context_leaves_it_as_it_was():
    from hydra.core.global_hydra import GlobalHydra

    register()
    with initialize_config_module(CONFIG_MODULE, version_base="1.3"):
        outer = GlobalHydra.instance().hydra
        assert default_conf(["seed=7"]).seed == 7
        assert GlobalHydra.instance().hydra is outer
        assert compose("learn", overrides=["seed=3"]).seed == 3
    assert not GlobalHydra.instance().is_initialized()
