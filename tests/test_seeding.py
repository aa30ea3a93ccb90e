"""The ``database`` config group's seeding options (cmpx/seeding.py,
configs/database/): each names a committed database of this checkout, resolved
against it from any directory; a missing one is bad input naming it."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest

from cmpx import cli, seeding
from cmpx.config import default_conf
from cmpx.database import Database

ROOT = Path(__file__).resolve().parents[1]

#: Each packaged option and the committed file it names (None: no database).
OPTIONS = {
    "default": None,  # the old name of empty
    "empty": None,
    "fig5": "results/fig5/runs/learn/database.npz",
    "panda_fig5": "results/panda/fig5/runs/learn/database.npz",
    "payload": "results/generalization/runs/learn/database.npz",
}


def test_the_options_are_these_and_their_files_are_committed():
    assert seeding.CHECKOUT == ROOT
    found = seeding.seeding_options()
    assert found == {name: None if file is None else str(ROOT / file)
                     for name, file in OPTIONS.items()}
    for name, file in found.items():
        conf = default_conf([f"database={name}"], "loo")
        assert conf.database.path == file and conf.database.generalizer == "gpr"
        if file is not None:
            assert len(Database.load(file, n_kernels=conf.learner.n_kernels)) > 0


def test_the_payload_seed_is_over_tool_masses_and_fig5_over_positions():
    fig5 = Database.load(str(ROOT / OPTIONS["fig5"]), n_kernels=25)
    payload = Database.load(str(ROOT / OPTIONS["payload"]), n_kernels=25)
    assert len(fig5) == 13 and fig5.query_names in (None, ("x", "y"))
    assert len(payload) == 39 and payload.query_names == ("x", "y", "tool_mass")
    assert sorted(set(payload.queries[:, 2].tolist())) == [0.5, 1.5, 2.5]


def test_empty_is_the_default_and_default_still_names_it():
    empty = default_conf(["database=empty"], "loo").database
    assert default_conf([], "loo").database == empty
    assert default_conf(["database=default"], "loo").database == empty
    assert empty.path is None


def test_a_seeds_keys_can_be_overridden_and_a_users_path_stays_relative():
    conf = default_conf(["database=fig5", "database.generalizer=mean"], "loo")
    assert conf.database.generalizer == "mean"
    assert conf.database.path == str(ROOT / OPTIONS["fig5"])
    # A path of the user's own means what it says: relative to the current directory.
    assert default_conf(["database.path=my/db.npz"], "loo").database.path == "my/db.npz"
    assert default_conf(["database=fig5", "database.path=my/db.npz"],
                        "loo").database.path == "my/db.npz"


@pytest.mark.parametrize("command, extra", [
    ("loo", ()), ("expand", ()), ("rl", ("rl.init=database",))])
def test_a_missing_seed_file_exits_2_naming_it_and_the_option(command, extra, tmp_path,
                                                               monkeypatch, capsys):
    # A cmpx installed from its wheel: the checkout is site-packages, no results/ in it.
    wheel = tmp_path / "site-packages"
    monkeypatch.setattr(seeding, "CHECKOUT", wheel)
    out = tmp_path / "out"
    assert cli.main([command, "database=fig5", *extra, f"hydra.run.dir={out}"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith(f"cmpx {command}: database=fig5: its database "
                          f"{wheel / OPTIONS['fig5']} is missing")
    assert "database.path=<a database.npz>" in err
    assert not out.exists()


def test_learn_ignores_the_seed(tmp_path, monkeypatch):
    # Protocol (a) starts from an empty database by definition, as it always
    # ignored database.path: even a missing seed is not looked at.
    monkeypatch.setattr(seeding, "CHECKOUT", tmp_path / "site-packages")
    composed = cli.preflight("learn", ["database=fig5", f"hydra.run.dir={tmp_path / 'out'}"])
    assert composed is not None and composed.conf.database.path.endswith(OPTIONS["fig5"])


def test_rl_from_a_seed_passes_the_checks(tmp_path):
    composed = cli.preflight("rl", ["rl.init=database", "database=fig5",
                                    f"hydra.run.dir={tmp_path / 'out'}"])
    assert composed is not None and composed.conf.database.path == str(ROOT / OPTIONS["fig5"])


def _user_seed(tmp_path: Path, path: str) -> Path:
    mine = tmp_path / "my_configs" / "database"
    mine.mkdir(parents=True)
    (mine / "mine.yaml").write_text(f"defaults:\n  - empty\n  - _self_\npath: {path}\n"
                                    "generalizer: mean\n")
    return mine.parent


def test_a_users_seed_in_config_dir_works(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "seeds").mkdir()
    shutil.copy(ROOT / OPTIONS["fig5"], tmp_path / "seeds" / "db.npz")
    configs = _user_seed(tmp_path, "seeds/db.npz")  # relative to the current directory
    # The preflight loads and checks the database; --cfg job then prints the config.
    assert cli.main(["loo", "--config-dir", str(configs), "database=mine",
                     "--cfg", "job"]) == 0
    printed = capsys.readouterr().out
    assert "path: seeds/db.npz" in printed and "generalizer: mean" in printed


def test_a_users_seed_whose_file_is_missing_exits_2_naming_it(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    configs = _user_seed(tmp_path, "seeds/none.npz")
    assert cli.main(["loo", "--config-dir", str(configs), "database=mine"]) == 2
    err = capsys.readouterr().err
    assert err == "cmpx loo: database.path: database 'seeds/none.npz': no such file\n"


def _table(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _rows(path: Path) -> dict[int, dict[str, str]]:
    """A one-mass table's rows by hole."""
    return {int(row["hole"]): row for row in _table(path)}


@pytest.mark.parametrize("option, extra, committed", [
    ("fig5", (), "results/fig5/runs/loo_gpr"),
    ("panda_fig5", ("experiment=panda",), "results/panda/fig5/runs/loo_gpr")])
def test_loo_from_a_seed_gives_the_committed_epochs(cmpx, option, extra, committed):
    # From a directory outside the checkout. Each hole's estimate is fitted to the
    # seed's other 12 holes whatever task.only selects (protocols.leave_one_out_initial;
    # the GP's random_state is the seed) and a hole's noise is its own, so three holes
    # give their rows of a 13-hole run: measured bit for bit against `cmpx loo
    # database=fig5` in full.
    holes = [0, 6, 12]
    result = cmpx("loo", f"database={option}", *extra,
                  f"task.only=[{','.join(map(str, holes))}]", "log.mcap=false", "nthread=1",
                  "hydra.run.dir=out")
    assert result.returncode == 0, result.stderr
    mine = _rows(cmpx.cwd / "out" / "summary.csv")
    theirs = _rows(ROOT / committed / "summary.csv")
    assert sorted(mine) == holes
    for k in holes:
        for key in ("epochs", "converged", "initial"):
            assert mine[k][key] == theirs[k][key], (k, key)
        # Not to the last digit: this machine's runs of the committed database differ
        # from the committed run by up to 8e-7 relative in e_p (hole 0 of fig5), with
        # database.path= as with database=fig5.
        for key in ("e_p_first", "e_p_last", "gp_std"):
            assert float(mine[k][key]) == pytest.approx(float(theirs[k][key]), rel=1e-5)


def test_expand_from_the_payload_seed_at_its_masses(cmpx):
    # database.gpr_restarts=0: the GP over (x, y, tool_mass) fitted from its one
    # start, not four (3/4 of the run's CPU); what is tested is the seed's masses.
    result = cmpx("expand", "database=payload", "task.tool_masses=[0.5,1.5,2.5]",
                  "database.gpr_restarts=0", "task.only=[6]", "log.mcap=false", "nthread=1",
                  "hydra.run.dir=out")
    assert result.returncode == 0, result.stderr
    rows = _table(cmpx.cwd / "out" / "summary.csv")
    assert sorted(float(r["tool_mass"]) for r in rows) == [0.5, 1.5, 2.5]
    assert all(r["converged"] == "True" and r["initial"] == "gpr" for r in rows)
    grown = Database.load(str(cmpx.cwd / "out" / "database.npz"), n_kernels=25)
    assert len(grown) == 39 + 3 and grown.metadata["seeded_from"]["entries"] == 39



def test_a_committed_seed_of_another_robot_is_bad_input_though_it_predates_the_record(
        capsys, tmp_path, monkeypatch):
    """The committed databases have no robot record; their seeding options declare
    the robot they were learned on (database.learned_on), which is checked."""
    from cmpx.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["loo", "database=panda_fig5", "hydra.run.dir=run"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("cmpx loo: robot: database.path=")
    assert "learned on robot 'panda'" in err and "this run's robot is 'lwr4'" in err
    assert list(tmp_path.iterdir()) == []
