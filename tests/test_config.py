"""The YAML group files and the dataclass defaults say the same thing."""

from dataclasses import asdict

import pytest
from hydra import compose, initialize_config_module

from cmpx.config import (
    ConfigError,
    ControllerConf,
    DatabaseConf,
    LearnerConf,
    RobotConf,
    TaskConf,
    default_conf,
    default_holes,
    register,
    spanning_order,
    to_conf,
    validate,
)


@pytest.fixture(scope="module")
def composed():
    register()
    with initialize_config_module("cmpx.configs", version_base="1.3"):
        yield {cmd: to_conf(compose(cmd)) for cmd in ("learn", "loo", "expand")}


def test_yaml_defaults_match_the_dataclasses(composed):
    conf = composed["learn"]
    assert asdict(conf.robot) == asdict(RobotConf())
    assert asdict(conf.controller) == asdict(ControllerConf())
    assert asdict(conf.learner) == asdict(LearnerConf())
    assert asdict(conf.database) == asdict(DatabaseConf())
    assert asdict(conf.task) == asdict(TaskConf())
    assert composed["loo"] == composed["expand"] == conf


def test_default_holes_are_the_papers_diamond():
    holes = default_holes()
    assert len(holes) == 13
    grid = {(round((x - 0.55) / 0.05), round(y / 0.05)) for x, y in holes}
    assert grid == {(i, j) for i in range(-2, 3) for j in range(-2, 3) if abs(i) + abs(j) <= 2}


def test_default_order_starts_with_the_tips_and_covers_every_hole():
    holes = default_holes()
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


def test_validation_names_nested_keys():
    conf = default_conf()
    conf.task.dmp.alpha_s = -1.0
    with pytest.raises(ConfigError, match=r"^task\.dmp\.alpha_s: must be > 0"):
        validate(conf)
