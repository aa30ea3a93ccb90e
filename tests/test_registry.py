"""The extension points' registries (cmpx/registry.py): each name list written once,
read without the heavy libraries, and a generalizer of one's own added from outside
the package by docs/extending.md's recipe (a module on PYTHONPATH, named in a group
file of --config-dir), run as written there."""

from __future__ import annotations

import ast
import csv
import functools
import os
import re
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import ROOT

from cmpx.errors import ConfigError
from cmpx.registry import (
    GENERALIZERS,
    LEARNING_LAWS,
    RL_METHODS,
    ROBOTS,
    STABILITY_AXES,
    TASKS,
    Registry,
)

# A generalizer of one's own, as a researcher writes it: outside the package,
# built on the public base class, its fits counted in a file so that the test
# sees it was the one used.
TOY = '''
import os
import re

import numpy as np

from cmpx.database.generalize import Generalizer


class NearestGeneralizer(Generalizer):
    """F of eq 23 by the nearest example's weights."""

    def _fit(self, C, W):
        with open(os.environ["TOY_FITS"], "a") as f:
            f.write(f"{len(C)}\\n")

    def _predict(self, C_new):
        d = np.linalg.norm(C_new[:, None, :] - self._C[None], axis=-1)
        mean = self._W[np.argmin(d, axis=1)]
        return mean, np.zeros_like(mean)
'''

# Three holes (near tip, centre, far tip): each left-out hole's database has two
# entries, so the generalizer is fitted; a 1 s movement, two epochs.
REDUCED = ["task.only=[0,6,12]", "task.t_approach=0.5", "task.t_insert=0.4", "task.t_hold=0.1",
           "learner.max_epochs=2", "nthread=1", "log.mcap=false"]


@pytest.fixture
def toy(tmp_path, monkeypatch):
    """A plugin folder on sys.path holding toy_generalizers.py; its fits are
    counted in ``toy.fits``."""
    plugins = tmp_path / "plugins"
    plugins.mkdir()
    (plugins / "toy_generalizers.py").write_text(TOY)
    monkeypatch.syspath_prepend(str(plugins))
    monkeypatch.setenv("TOY_FITS", str(tmp_path / "fits.txt"))
    return SimpleNamespace(plugins=plugins, fits=tmp_path / "fits.txt")


def _name_lists(tree: ast.AST, names: set[str]):
    """The tuple, list, set and dict literals holding two or more of ``names``."""
    for node in ast.walk(tree):
        items = node.keys if isinstance(node, ast.Dict) else getattr(node, "elts", None)
        if not isinstance(node, (ast.Tuple, ast.List, ast.Set, ast.Dict)) or items is None:
            continue
        found = {i.value for i in items if isinstance(i, ast.Constant) and i.value in names}
        if len(found) >= 2:
            yield node.lineno


@functools.cache
def _package_trees() -> list[tuple[str, ast.AST]]:
    """Every module of cmpx/, parsed once for the name lists' tests: (its path, its tree)."""
    return [(str(path.relative_to(ROOT)), ast.parse(path.read_text()))
            for path in sorted((ROOT / "cmpx").rglob("*.py"))]


# The plans of committed results name the parts they compare (and their
# styles): a part added to a registry must not change what they reproduce.
_PLANS = ("cmpx/analysis/generalization_runs.py", "cmpx/analysis/figures_generalization.py",
          "cmpx/analysis/rl_vs_ilc.py", "cmpx/analysis/robust.py")


# The rotational axes stand for the stability axes: "x", "y", "z" also name a
# query's or a log's columns.
@pytest.mark.parametrize("names", [set(GENERALIZERS), set(RL_METHODS),
                                   set(STABILITY_AXES) - {"x", "y", "z"}],
                         ids=["generalizers", "rl methods", "stability axes"])
def test_each_name_list_is_written_once(names):
    where = [name for name, tree in _package_trees() for _ in _name_lists(tree, names)]
    assert where.count("cmpx/registry.py") == 1
    assert [w for w in where if w not in ("cmpx/registry.py", *_PLANS)] == []


def test_the_names_are_read_without_the_heavy_libraries():
    code = ("import sys, cmpx.config, cmpx.registry as r; "
            "names = [*r.GENERALIZERS, *r.RL_METHODS, *r.ROBOTS.names()]; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('sklearn', 'mujoco', 'cma', 'scipy')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"


def test_the_config_groups_list_their_files(tmp_path):
    assert ROBOTS.names() == ["lwr4", "mjcf", "panda"]
    assert LEARNING_LAWS.names() == ["default", "robust"]
    assert "peg_in_hole" in TASKS.names()
    (tmp_path / "robot").mkdir()
    (tmp_path / "robot" / "my_arm.yaml").write_text("name: my_arm\n")
    assert ROBOTS.names(tmp_path) == ["lwr4", "mjcf", "my_arm", "panda"]


def test_a_registered_name_and_a_module_attribute_load_the_same_class():
    from cmpx.database.generalize import GPRGeneralizer, MeanGeneralizer

    assert GENERALIZERS["gpr"] is GPRGeneralizer
    assert GENERALIZERS.load("cmpx.database.generalize:MeanGeneralizer") is MeanGeneralizer
    assert GENERALIZERS.label("mean") == "mean baseline"
    assert GENERALIZERS.label("my_mod:Mine") == "my_mod:Mine"


@pytest.mark.parametrize("name, message", [
    ("knn", "unknown generalizer 'knn', valid: 'gpr', 'lwr', 'mean'"),
    ("no_such_module:X", "no Python module 'no_such_module'"),
    ("json:nothing", "'json' defines no nothing"),
    ("json:loads", "'json:loads' is not a cmpx.database.generalize.Generalizer"),
    ("json", "unknown generalizer 'json'"),
])
def test_a_bad_name_is_one_line_naming_the_key(name, message):
    with pytest.raises(ConfigError) as exc:
        GENERALIZERS.check(name)
    text = str(exc.value)
    assert text.startswith("database.generalizer: ") and message in text, text
    assert "\n" not in text


def test_add_registers_a_short_name_for_one_process():
    points = Registry("rl.method", None, {})
    points.add("copy", "copy:deepcopy", label="deep copy")
    assert list(points) == ["copy"] and points.label("copy") == "deep copy"
    import copy

    assert points.load("copy") is copy.deepcopy
    with pytest.raises(ValueError, match="taken"):
        points.add("copy", "copy:copy")


def test_a_robot_module_is_checked_for_its_robot():
    from cmpx.sim.robots import RobotModel

    assert isinstance(ROBOTS.declared("robot.module", "cmpx.sim.panda"), RobotModel)
    with pytest.raises(ConfigError, match=r"^robot\.module: 'json' defines no ROBOT"):
        ROBOTS.declared("robot.module", "json")


def test_an_outside_generalizer_is_the_one_the_protocols_build(toy):
    from cmpx import protocols
    from cmpx.config import default_conf

    conf = default_conf(["database.generalizer=toy_generalizers:NearestGeneralizer"])
    setup = SimpleNamespace(conf=conf, query_names=("x", "y"))
    gen = protocols.generalizer(setup)
    assert type(gen).__name__ == "NearestGeneralizer"
    C, W = np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([[1.0, 2.0], [3.0, 4.0]])
    assert np.array_equal(gen.fit(C, W).predict(np.array([[0.9, 0.1]])), [[3.0, 4.0]])
    assert toy.fits.read_text() == "2\n"


def _recipe() -> dict[str, str]:
    """docs/extending.md's generalizer of one's own: each code block under its
    first line, a comment naming its file."""
    text = (ROOT / "docs" / "extending.md").read_text()
    section = text.split("## A generalizer", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```(?:python|yaml)\n# (\S+)\n(.*?)```", section, re.S)
    return dict(blocks)


def test_the_recipe_of_extending_md_runs(tmp_path, monkeypatch):
    from conftest import run_cmpx, run_cmpx_here

    files = _recipe()
    assert sorted(files) == ["my_configs/database/nearest.yaml", "plugins/my_generalizers.py"]
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    path = os.pathsep.join(p for p in ("plugins", os.environ.get("PYTHONPATH")) if p)
    out = tmp_path / "run"
    done = run_cmpx("loo", "--config-dir", "my_configs", "database=nearest", *REDUCED,
                    f"hydra.run.dir={out}", cwd=tmp_path, env={"PYTHONPATH": path})
    assert done.returncode == 0, done.stderr
    with open(out / "summary.csv") as f:
        rows = [r for r in csv.DictReader(f) if r["protocol"] == "loo"]
    assert [r["initial"] for r in rows] == ["my_generalizers:NearestGeneralizer"] * 3
    # A class the module does not define is bad input: one line, no directory.
    # The run above found the module on PYTHONPATH; this check needs no process
    # of its own: the plugin folder on this one's sys.path, its module dropped after.
    monkeypatch.syspath_prepend(str(tmp_path / "plugins"))
    bad = tmp_path / "bad"
    try:
        done = run_cmpx_here("loo", "--config-dir", "my_configs", "database=nearest", *REDUCED,
                             "database.generalizer=my_generalizers:Missing",
                             f"hydra.run.dir={bad}", cwd=tmp_path)
    finally:
        sys.modules.pop("my_generalizers", None)
    assert done.returncode == 2
    assert done.stderr.strip() == ("cmpx loo: database.generalizer: 'my_generalizers' "
                                   "defines no Missing")
    assert not bad.exists()


def test_extending_md_registers_a_generalizer_in_one_place():
    text = (ROOT / "docs" / "extending.md").read_text()
    section = text.split("## A generalizer", 1)[1].split("\n## ", 1)[0]
    assert "cmpx/config.py" not in section
    assert section.count("`cmpx/registry.py`") == 1
