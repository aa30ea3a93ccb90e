"""Bring your own arm: ``cmpx export-robot`` writes a built-in arm as an MJCF file,
``robot=mjcf robot.file=...`` learns from it with the built-in's numbers, a URDF with
package:// meshes, fixed links and a mimic gripper learns too, and a model file
that cannot be used is bad input (exit 2, one line)."""

from __future__ import annotations

import re

import mujoco
import numpy as np
import pandas as pd
import pytest
from conftest import run_cmpx_here
from model_files import box_stl, chain_mjcf, lwr_urdf

QUICK = ["experiment=quick", "log.mcap=false", "nthread=1"]
#: The LWR-4's own joint keys and elbow-up posture, for the URDF of its links.
LWR_KEYS = ["robot.joint_damping=0.5", "robot.frictionloss=0.5", "robot.armature=0.1",
            "robot.rated_payload=7.0", "robot.posture=[0.0,-0.5,0.0,1.6,0.0,-1.05,0.0]"]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """Both built-in arms exported into one folder by the command line."""
    folder = tmp_path_factory.mktemp("export")
    for robot in ("lwr4", "panda"):
        done = run_cmpx_here("export-robot", f"robot={robot}", f"export.dir={folder}",
                             cwd=folder)
        assert done.returncode == 0, done.stderr
        assert f"cmpx learn --config-dir {folder} robot={robot}_file" in done.stdout
    return folder


def _learn(folder, *args):
    run = folder / "_".join(a.replace("/", "_").replace("=", "-") for a in args)[:80]
    done = run_cmpx_here("learn", *QUICK, *args, f"hydra.run.dir={run}", cwd=folder)
    assert done.returncode == 0, done.stderr
    return pd.read_csv(run / "epochs.csv"), pd.read_csv(run / "summary.csv")


def test_export_writes_the_model_file_and_a_robot_config_naming_it(exported):
    for robot, flange in (("lwr4", "lwr_link7"), ("panda", "panda_tool_mount")):
        xml = exported / "robot" / f"{robot}_file.xml"
        config = (exported / "robot" / f"{robot}_file.yaml").read_text()
        assert f"file: {xml}" in config and f"flange: {flange}" in config
        assert "  - mjcf" in config and f"name: {robot}_file" in config
        mujoco.MjSpec.from_file(str(xml)).compile()  # MuJoCo reads it on its own


def test_the_file_holds_every_number_at_full_precision(exported):
    from cmpx.sim.panda import FRICTION_LOSS, LINKS

    text = (exported / "robot" / "panda_file.xml").read_text()
    # values MuJoCo's own writer would round to 6 digits
    assert f'frictionloss="{float(FRICTION_LOSS[0])!r}"' in text
    assert f'mass="{LINKS[6].mass!r}"' in text
    assert '<numeric name="rated_payload" data="3.0"' in text


#: A 1 s movement (quick's is 2 s) and an e_c at which the holes take 1 to 3 epochs,
#: the last of them learned: the same numbers hold at every step of any movement.
SHORT = ["task.t_approach=0.5", "task.t_insert=0.4", "task.t_hold=0.1", "learner.e_c=12",
         "learner.max_epochs=3"]


@pytest.mark.parametrize("robot", ["lwr4", "panda"])
def test_learning_from_the_exported_file_gives_the_built_in_numbers(exported, robot):
    built_in, built_in_summary = _learn(exported, f"robot={robot}", *SHORT)
    from_file, file_summary = _learn(exported, "--config-dir", str(exported),
                                     f"robot={robot}_file", *SHORT)
    assert list(file_summary["epochs"]) == list(built_in_summary["epochs"])
    assert len(from_file) == len(built_in) and len(built_in) > 3
    np.testing.assert_allclose(from_file["e_p"], built_in["e_p"], rtol=1e-9, atol=0)
    assert list(from_file["hole"]) == list(built_in["hole"])


@pytest.mark.parametrize("robot", ["lwr4", "panda"])
def test_the_reloaded_flange_follows_the_built_in_kinematics(exported, robot):
    from cmpx.config import default_conf
    from cmpx.sim.fingerprint import arm_model, model_fingerprint

    built_in = arm_model(default_conf([f"robot={robot}"]).robot)
    loaded = arm_model(default_conf([
        "robot=mjcf", f"robot.file={exported / 'robot' / f'{robot}_file.xml'}"]).robot)
    # the same arm to the fingerprint's grid: kinematic tree, inertias, joint ranges
    assert model_fingerprint(loaded) == model_fingerprint(built_in)
    site = f"{robot if robot == 'panda' else 'lwr'}_flange"
    d_built, d_loaded = mujoco.MjData(built_in), mujoco.MjData(loaded)
    lo, hi = built_in.jnt_range.T
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(100):
        q = rng.uniform(lo, hi)
        d_built.qpos[:], d_loaded.qpos[:] = q, q
        mujoco.mj_kinematics(built_in, d_built)
        mujoco.mj_kinematics(loaded, d_loaded)
        worst = max(worst, np.abs(d_loaded.site(f"arm_{site}").xpos
                                  - d_built.site(site).xpos).max())
        np.testing.assert_allclose(d_loaded.site(f"arm_{site}").xmat,
                                   d_built.site(site).xmat, atol=1e-12)
    assert worst < 1e-9


def test_a_urdf_with_package_meshes_fixed_links_and_a_mimic_gripper_learns(tmp_path):
    from cmpx.config import default_conf
    from cmpx.sim.scene import compile_scene

    urdf = lwr_urdf(tmp_path)
    keys = ["robot=mjcf", f"robot.file={urdf}", "robot.flange=tool_flange", *LWR_KEYS]
    conf = default_conf(keys)
    model = compile_scene(conf.robot, conf.task)
    # the fingers' joints and their mimic equality are gone; one motor per arm joint
    assert model.njnt == model.nu == 7 and model.neq == 0
    assert [model.joint(j).name for j in range(7)] == [f"arm_lwr_joint{k}" for k in range(1, 8)]
    np.testing.assert_array_equal(model.actuator_ctrlrange[:, 1],
                                  [176, 176, 100, 100, 100, 38, 38])  # the URDF's efforts
    # the fixed links survive (fusestatic off): the tool hangs on the named one
    tool = model.body("tool")
    assert model.body(int(model.body_parentid[tool.id])).name == "arm_tool_flange"
    for name in ("arm_hand", "arm_finger_left", "arm_finger_right"):
        assert model.body_gravcomp[model.body(name).id] == 1.0  # part of the arm
    arm_meshes = [model.mesh(k).name for k in range(model.nmesh)
                  if model.mesh(k).name.startswith("arm_")]
    assert len(arm_meshes) == 2, arm_meshes  # the collision boxes; the .dae visuals not loaded
    _, summary = _learn(tmp_path, *keys)
    assert summary["converged"].all(), summary


def _bad(tmp_path, *overrides) -> str:
    done = run_cmpx_here("learn", "robot=mjcf", *overrides, "--cfg", "job", cwd=tmp_path)
    assert done.returncode == 2, (done.stdout[-300:], done.stderr)
    err = done.stderr.strip()
    assert err.count("\n") == 0 and "Traceback" not in err, err
    assert not any(tmp_path.iterdir()) or all(p.suffix in (".xml", ".dae", ".urdf", ".stl")
                                              for p in tmp_path.rglob("*") if p.is_file())
    return err


def test_bad_model_files_are_bad_input(tmp_path):
    good = chain_mjcf(tmp_path / "good.xml")
    (tmp_path / "link.dae").write_text("<COLLADA/>")
    cases = {
        "a .dae collision mesh": (chain_mjcf(tmp_path / "dae.xml", mesh="link.dae"),
                                  [], r"robot\.file: .*dae\.xml: mesh link\.dae is COLLADA"),
        "a chain of 4 hinges": (chain_mjcf(tmp_path / "four.xml", hinges=4), [],
                                r"robot\.file: .*four\.xml: .*no chain of >= 6 hinge joints, "
                                r"only 4"),
        "a missing file": (tmp_path / "nosuch.xml", [], r"robot\.file: .*nosuch\.xml: no such"),
        "malformed XML": (tmp_path / "broken.xml", [], r"robot\.file: .*broken\.xml: malformed"),
        "a named flange that does not exist": (good, ["robot.flange=nosuch"],
                                               r"robot\.flange: .*good\.xml has no body or "
                                               r"site 'nosuch'"),
        "a 1e-6 kg link": (chain_mjcf(tmp_path / "light.xml",
                                      masses=[2, 2, 1e-6, 2, 2, 2, 2]), [],
                           r"robot\.file: .*light\.xml: the link of joint 'joint3' .* "
                           r"weighs 1e-06 kg, under 1 g"),
    }
    (tmp_path / "broken.xml").write_text("<mujoco><worldbody></mujoco>")
    for what, (path, extra, pattern) in cases.items():
        err = _bad(tmp_path, f"robot.file={path}", "robot.rated_payload=5", *extra)
        assert re.search(pattern, err), (what, err)


def test_a_urdf_visual_dae_is_fine_but_a_collision_dae_is_not(tmp_path):
    urdf = lwr_urdf(tmp_path)
    text = urdf.read_text().replace("meshes/finger.stl", "meshes/finger.dae")
    (urdf.parent.parent / "meshes" / "finger.dae").write_text("<COLLADA/>")
    bad = urdf.with_name("dae.urdf")
    bad.write_text(text)
    err = _bad(tmp_path, f"robot.file={bad}", *LWR_KEYS)
    assert re.search(r"robot\.file: .*dae\.urdf: mesh package://test_arm/meshes/finger\.dae "
                     r"is COLLADA", err), err


def test_the_file_keys_are_only_for_a_model_file(tmp_path):
    err = _bad(tmp_path, "robot=lwr4", "robot.flange=lwr_link7")
    assert "robot.flange: only an arm from a model file (robot=mjcf) reads it" in err
    assert "robot.file: " in _bad(tmp_path)  # robot=mjcf without a file


def test_a_mesh_file_beside_an_mjcf_is_found_from_anywhere(tmp_path):
    from cmpx.config import default_conf
    from cmpx.sim.fingerprint import arm_model

    box_stl(tmp_path / "arm" / "meshes" / "link.stl", (0.05, 0.05, 0.1))
    path = chain_mjcf(tmp_path / "arm" / "arm.xml", mesh="meshes/link.stl")
    model = arm_model(default_conf(["robot=mjcf", f"robot.file={path}",
                                    "robot.rated_payload=5"]).robot)
    assert model.nmesh == 1 and model.nu == 7


def test_an_arm_from_a_file_exports_with_its_meshes(tmp_path):
    from cmpx.config import default_conf
    from cmpx.sim.fingerprint import arm_model, model_fingerprint

    done = run_cmpx_here("export-robot", "experiment=iiwa", f"export.dir={tmp_path}",
                         cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    meshes = sorted(p.name for p in (tmp_path / "robot" / "iiwa_file_meshes").iterdir())
    assert meshes == [f"link_{k}.stl" for k in range(8)]
    exported = default_conf(["robot=mjcf", f"robot.file={tmp_path / 'robot' / 'iiwa_file.xml'}",
                             "robot.flange=arm_link_7"])
    source = default_conf(["experiment=iiwa"])
    assert exported.robot.rated_payload == 14.0  # from the file's numeric
    assert model_fingerprint(arm_model(exported.robot)) == \
        model_fingerprint(arm_model(source.robot))


def test_export_needs_a_folder_and_a_name_it_can_use(tmp_path):
    from cmpx.config import default_conf
    from cmpx.errors import ConfigError
    from cmpx.sim.model_file.export import export_name

    conf = default_conf(["export.dir=out"], command="export-robot")
    assert export_name(conf.export, conf.robot) == "lwr4_file"
    conf.export.name = "my arm"
    with pytest.raises(ConfigError, match=r"^export\.name: 'my arm' must be letters"):
        export_name(conf.export, conf.robot)
    conf.export.dir = None
    with pytest.raises(ConfigError, match=r"^export\.dir: required"):
        export_name(conf.export, conf.robot)
    done = run_cmpx_here("export-robot", "robot=panda", cwd=tmp_path)
    assert done.returncode == 2 and "export.dir" in done.stderr
    assert done.stderr.count("\n") == 1 and not any(tmp_path.iterdir())


def test_a_site_as_the_flange_carries_the_tool_at_its_frame(exported):
    from cmpx.config import default_conf
    from cmpx.sim.scene import compile_scene

    conf = default_conf(["robot=mjcf", f"robot.file={exported / 'robot' / 'panda_file.xml'}",
                         "robot.flange=panda_flange"])
    # the site, 0.107 m out along link 7's axis, is not turned as the Panda's tool mount
    # is: the peg-down start pose is out of reach there, so no start keyframe
    model = compile_scene(conf.robot, conf.task, start_keyframe=False)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    tool = model.body("tool")
    assert model.body(int(model.body_parentid[tool.id])).name == "arm_panda_flange_tool"
    np.testing.assert_allclose(data.xpos[tool.id], data.site("arm_panda_flange").xpos,
                               atol=1e-12)
    np.testing.assert_allclose(data.xmat[tool.id], data.site("arm_panda_flange").xmat,
                               atol=1e-12)


def test_the_file_keys_are_checked_against_the_file(tmp_path):
    path = chain_mjcf(tmp_path / "arm.xml")
    cases = {
        "robot.joints=[joint1,joint2,joint3,joint4,joint5,nosuch]":
            r"robot\.joints: 'nosuch' is not a joint .* \(those are: joint1, ",
        "robot.joints=[joint2,joint1,joint3,joint4,joint5,joint6]":
            r"robot\.joints: must be in chain order",
        "robot.torque_limits=[1,2,3]": r"robot\.torque_limits: must be 7 positive values",
        "robot.posture=[0.0]": r"robot\.posture: must be 7 angles",
    }
    for override, pattern in cases.items():
        err = _bad(tmp_path, f"robot.file={path}", "robot.rated_payload=5", override)
        assert re.search(pattern, err), (override, err)
    err = _bad(tmp_path, f"robot.file={path}")  # a file that states no payload
    assert "robot.rated_payload: " in err and "states no rated payload" in err
