"""A database records the robot it was learned on, and another robot's database is
bad input for loo, expand and rl (cmpx.sim.fingerprint, load_database)."""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest

from cmpx import protocols, seeding
from cmpx.commands import InputError
from cmpx.config import default_conf
from cmpx.database import FORMAT_VERSION, Database, DatabaseError
from cmpx.learner import Setup
from cmpx.seeding import load_database
from cmpx.sim.fingerprint import arm_model, model_fingerprint, robot_fingerprint, robot_identity
from cmpx.sim.lwr4 import build_lwr4_spec

QUICK = ("experiment=quick",)
OLD = "written before databases recorded their robot; the robot could not be checked"


def _conf(*overrides: str, command: str = "loo"):
    return default_conf([*QUICK, *overrides], command)


def _reading(conf, path):
    """``conf`` with ``database.path=path``."""
    return dataclasses.replace(conf, database=dataclasses.replace(conf.database, path=str(path)))


def _learned(path, *overrides: str):
    """A database as ``cmpx learn experiment=quick <overrides>`` writes it (the run's
    :func:`cmpx.protocols.new_database`), one 0.1 Nm TP per hole, saved at ``path``."""
    conf = _conf(*overrides, command="learn")
    setup = Setup.from_conf(conf)
    db = protocols.new_database(setup)
    for k in protocols.selected_holes(setup):
        tp = np.full((conf.learner.n_kernels, setup.model.nu), 0.1)
        protocols.add_entry(setup, db, k, tp, 3, "learn")
    db.save(path)
    return path


@pytest.fixture(scope="module")
def panda_db(tmp_path_factory):
    return _learned(tmp_path_factory.mktemp("panda") / "database.npz", "robot=panda")


@pytest.fixture(scope="module")
def lwr4_db(tmp_path_factory):
    return _learned(tmp_path_factory.mktemp("lwr4") / "database.npz")


def _rewrite_header(src, dst, **changes):
    """Copy a database with header fields changed (None: removed); the checksum
    covers only the arrays, so the copy still loads."""
    with np.load(src, allow_pickle=False) as z:
        members = {k: z[k] for k in z.files}
    header = json.loads(members["header"].tobytes().decode())
    for key, value in changes.items():
        if value is None:
            header.pop(key, None)
        else:
            header[key] = value
    members["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    with open(dst, "wb") as f:
        np.savez(f, **members)
    return dst


def _warnings(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records
            if r.name == "cmpx" and r.levelname == "WARNING"]


# ------------------------------------------------------------------ the header


def test_the_header_records_the_robot_and_a_round_trip_keeps_it(lwr4_db):
    db = Database.load(lwr4_db)
    run = robot_identity(_conf().robot)
    assert db.robot == run
    assert set(db.robot) == {"name", "n_joints", "fingerprint", "fingerprint_version", "config"}
    assert db.robot["name"] == "lwr4" and db.robot["n_joints"] == db.n_dofs == 7
    assert db.robot["config"] == {"module": "cmpx.sim.lwr4", "joint_damping": 0.5,
                                  "frictionloss": 0.5, "armature": 0.1, "gravcomp": True,
                                  "timestep": 0.001, "rated_payload": 7.0}
    with np.load(lwr4_db, allow_pickle=False) as z:
        header = json.loads(z["header"].tobytes().decode())
    # a new top-level key: older readers ignore it, so the version stays
    assert header["format_version"] == FORMAT_VERSION == 1 and header["robot"] == run
    for copy in (db.copy(), db.subset([2, 0]), db.without(1)):
        assert copy.robot == run
    assert db.copy() == db
    other = db.copy()
    other.robot["name"] = "panda"  # the attribute is the copy's own
    assert db.robot["name"] == "lwr4"
    assert Database(25, 7) != Database(25, 7, robot=run)


def test_a_robot_record_is_checked(tmp_path, lwr4_db):
    fp = "0" * 64
    with pytest.raises(ValueError, match="n_joints=6, the TPs n_dofs=7"):
        Database(25, 7, robot={"name": "lwr4", "n_joints": 6, "fingerprint": fp})
    with pytest.raises(ValueError, match="name"):
        Database(25, 7, robot={"n_joints": 7, "fingerprint": fp})
    with pytest.raises(ValueError, match="fingerprint"):
        Database(25, 7, robot={"name": "lwr4", "n_joints": 7})
    bad = _rewrite_header(lwr4_db, tmp_path / "bad.npz", robot=["lwr4"])
    with pytest.raises(DatabaseError, match=r"invalid header \(robot must be a dict") as exc:
        Database.load(bad)
    assert str(bad) in str(exc.value) and "\n" not in str(exc.value)


def test_a_file_without_the_robot_loads(tmp_path, lwr4_db):
    old = _rewrite_header(lwr4_db, tmp_path / "old.npz", robot=None)
    db = Database.load(old)
    assert db.robot is None and len(db) == 3
    db.save(tmp_path / "again.npz")  # and is written back without one
    assert Database.load(tmp_path / "again.npz").robot is None


# -------------------------------------------------------------- the fingerprint


def test_the_fingerprint_tells_the_arms_apart_and_repeats():
    lwr4, panda = _conf().robot, _conf("robot=panda").robot
    a = robot_fingerprint(lwr4)
    assert len(a) == 64 and int(a, 16) >= 0
    assert robot_fingerprint(lwr4) == a == model_fingerprint(arm_model(lwr4))
    assert robot_fingerprint(panda) == robot_fingerprint(panda) != a


@pytest.mark.parametrize("arm", [(), ("robot=panda",)], ids=["lwr4", "panda"])
def test_the_fingerprint_leaves_out_the_dynamics_keys(arm):
    conf = _conf(*arm).robot  # the LWR-4 is the default arm
    assert conf.name == ("panda" if arm else "lwr4")
    swept = dataclasses.replace(conf, joint_damping=2.5, frictionloss=1.5, armature=0.3,
                                gravcomp=not conf.gravcomp, timestep=0.002)
    assert robot_fingerprint(swept) == robot_fingerprint(conf)


def test_the_fingerprint_sees_the_model_and_not_the_last_bits():
    robot = _conf().robot
    reference = robot_fingerprint(robot)
    # The CAD masses (13.6 kg) instead of the datasheet's 16 kg: another inertial model.
    cad = build_lwr4_spec(robot, total_mass=None).compile()
    assert model_fingerprint(cad) != reference
    longer = arm_model(robot)
    longer.body_pos[3, 2] += 1e-3  # a link 1 mm longer
    assert model_fingerprint(longer) != reference
    # What another CPU or libm may change (a few ulp) does not change it.
    noisy = arm_model(robot)
    for field in ("body_pos", "body_mass", "body_ipos", "body_inertia", "jnt_range"):
        getattr(noisy, field)[:] *= 1 + 4e-16
    assert model_fingerprint(noisy) == reference


# ----------------------------------------------------------------- on loading


def test_another_robots_database_is_bad_input(panda_db):
    with pytest.raises(InputError) as exc:
        load_database(_reading(_conf(), panda_db))
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("robot: "), msg
    assert f"database.path={panda_db} was learned on robot 'panda' (7 joints, model " in msg
    assert "this run's robot is 'lwr4'" in msg
    assert robot_fingerprint(_conf("robot=panda").robot)[:12] in msg


def test_the_same_robot_name_with_another_model_is_bad_input(tmp_path, lwr4_db):
    record = dict(Database.load(lwr4_db).robot, fingerprint="f" * 64)
    changed = _rewrite_header(lwr4_db, tmp_path / "changed.npz", robot=record)
    with pytest.raises(InputError, match=r"^robot: .*model ffffffffffff\).*'lwr4' "
                                         r"\(7 joints, model .*model differs"):
        load_database(_reading(_conf(), changed))


def test_the_same_robot_loads_without_a_word(caplog, panda_db):
    # other damping and friction on the same arm: a sweep, not another robot
    panda = _conf("robot=panda")
    conf = dataclasses.replace(panda, robot=dataclasses.replace(
        panda.robot, joint_damping=1.0, frictionloss=0.2))
    assert conf.robot.joint_damping != panda.robot.joint_damping
    with caplog.at_level("WARNING", logger="cmpx"):
        db = load_database(_reading(conf, panda_db))
    assert len(db) == 3 and _warnings(caplog) == []


def test_a_database_without_its_robot_loads_with_one_line(tmp_path, caplog, capsys, lwr4_db,
                                                          monkeypatch):
    old = _rewrite_header(lwr4_db, tmp_path / "old.npz", robot=None)
    conf = _reading(_conf(), old)
    with caplog.at_level("WARNING", logger="cmpx"):
        assert len(load_database(conf)) == 3
    assert _warnings(caplog) == [f"database.path={old}: {OLD}"]
    # Before logging is configured (the CLI's preflight): the same line on stderr.
    monkeypatch.setattr(seeding.log, "hasHandlers", lambda: False)
    load_database(conf)
    assert capsys.readouterr().err == f"cmpx: warning: database.path={old}: {OLD}\n"


def test_another_controller_or_e_c_is_a_warning(caplog, lwr4_db):
    conf = _reading(_conf("controller=stiff", "learner.e_c=30"), lwr4_db)
    with caplog.at_level("WARNING", logger="cmpx"):
        assert len(load_database(conf)) == 3
    (line,) = _warnings(caplog)
    assert line == (f"database.path={lwr4_db}: learned with controller 'compliant', e_c 23.59, "
                    "this run has controller 'stiff', e_c 30; its TPs seed this run as they are")


@pytest.mark.parametrize("path, overrides", [
    ("results/fig5/runs/learn/database.npz", ()),
    ("results/panda/fig5/runs/learn/database.npz", ("experiment=panda",)),
])
def test_the_committed_databases_load_for_their_robot(caplog, path, overrides):
    from conftest import ROOT

    conf = _reading(default_conf(list(overrides), "loo"), ROOT / path)
    with caplog.at_level("WARNING", logger="cmpx"):
        assert len(load_database(conf)) == 13
    assert _warnings(caplog) == [f"database.path={ROOT / path}: {OLD}"]  # written before


# ------------------------------------------------------------- the command line


@pytest.mark.parametrize("command", ["loo", "expand"])
def test_the_cli_refuses_a_panda_database_for_the_lwr4(cmpx, panda_db, command):
    shutil.copy(panda_db, cmpx.cwd / "panda.npz")
    done = cmpx(command, "experiment=quick", "database.path=panda.npz")
    assert done.returncode == 2, done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and "robot" in lines[0], done.stderr
    assert lines[0].startswith(f"cmpx {command}: robot: database.path=panda.npz was learned on "
                               "robot 'panda'"), lines[0]
    assert sorted(p.name for p in cmpx.cwd.iterdir()) == ["panda.npz"]  # no run directory


def test_a_seeded_expand_grows_this_runs_database_not_a_copy_of_the_seed(lwr4_db):
    """The grown database carries this run's settings and robot record (here another
    joint damping and e_c than the seed's), and the seed's entries unchanged."""
    conf = _conf("robot.joint_damping=0.7", "learner.e_c=30", command="expand")
    setup = Setup.from_conf(conf)
    seed = Database.load(lwr4_db)
    grown = protocols.seeded_database(setup, seed, str(lwr4_db))
    assert grown.robot == robot_identity(conf.robot) != seed.robot
    assert grown.robot["fingerprint"] == seed.robot["fingerprint"]  # the same arm
    assert grown.metadata["e_c"] == 30 and grown.metadata["seeded_from"]["path"] == str(lwr4_db)
    assert len(grown) == len(seed)
    for a, b in zip(grown, seed, strict=True):
        np.testing.assert_array_equal(a.query, b.query)
        np.testing.assert_array_equal(a.w_tau, b.w_tau)
        assert a.meta == b.meta
