"""robosuite's KUKA LBR iiwa 14 (its robot.xml and collision meshes vendored in
cmpx/sim/model_file/robosuite_iiwa/): read with robot=mjcf's defaults, placed by
experiment=iiwa where it reaches every hole, and learned as results/iiwa/ records."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd
from conftest import run_cmpx_here

ROOT = Path(__file__).resolve().parents[1]
IIWA = ROOT / "cmpx" / "sim" / "model_file" / "robosuite_iiwa" / "robot.xml"
RESULTS = ROOT / "results" / "iiwa"


def test_the_vendored_file_is_read_with_its_own_numbers():
    from cmpx.config import default_conf
    from cmpx.sim.fingerprint import arm_model
    from cmpx.sim.model_file import load_arm

    conf = default_conf(["robot=mjcf", f"robot.file={IIWA}", "robot.rated_payload=14"])
    arm = load_arm(conf.robot)
    assert arm.joints == tuple(f"joint_{k}" for k in range(1, 8)) and arm.removed == ()
    assert arm.flange_body == "right_hand"  # the joint-less child of link 7
    # the file's motors' ctrlrange, read here from the XML independently
    root = ET.parse(IIWA).getroot()
    motors = {m.get("joint"): float(m.get("ctrlrange").split()[1]) for m in root.iter("motor")}
    np.testing.assert_array_equal(arm.torque_limits, [motors[j] for j in arm.joints])
    np.testing.assert_array_equal(arm.damping, 0.1)
    masses = {b.get("name"): float(b.find("inertial").get("mass")) for b in root.iter("body")
              if b.get("name", "").startswith("link_")}
    model = arm_model(conf.robot)
    for name, mass in masses.items():  # the moving links, at the file's masses
        link = model.body(f"arm_{name}")
        assert model.body_mass[link.id] == mass and model.body_gravcomp[link.id] == 1.0
    assert len(masses) == 7 and model.nu == 7


def test_experiment_iiwa_reaches_every_hole_with_the_peg_down():
    from cmpx.config import default_conf
    from cmpx.sim.ik import arm_indices, start_configuration
    from cmpx.sim.scene import compile_scene
    from cmpx.tasks.peg_in_hole import unreachable_holes

    conf = default_conf(["experiment=iiwa"])
    assert conf.robot.name == "iiwa" and unreachable_holes(conf) == []
    model = compile_scene(conf.robot, conf.task)
    lo, hi = model.jnt_range[arm_indices(model)[0]].T
    worst = np.inf
    for x, y in conf.task.holes:
        for z in (conf.task.hole_top_z + conf.task.approach_height,
                  conf.task.hole_top_z - conf.task.insertion_depth):
            r = start_configuration(model, (x, y, z))
            assert r.converged, (x, y, z)
            worst = min(worst, np.minimum(r.q - lo, hi - r.q).min())
    assert np.degrees(worst) >= 27.0  # as configs/experiment/iiwa.yaml says


def test_a_hole_learns_as_the_committed_run_records(tmp_path):
    run = tmp_path / "run"
    done = run_cmpx_here("learn", "experiment=iiwa", "task.only=[6]", "log.mcap=false",
                         f"hydra.run.dir={run}", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    mine = pd.read_csv(run / "epochs.csv")
    committed = pd.read_csv(RESULTS / "runs" / "learn" / "epochs.csv")
    committed = committed[committed["hole"] == 6]
    assert list(mine["epoch"]) == list(committed["epoch"])
    np.testing.assert_allclose(mine["e_p"], committed["e_p"], rtol=1e-9, atol=0)


def test_the_committed_table_meets_the_issue():
    table = pd.read_csv(RESULTS / "table.csv")
    rows = {(r.protocol, r.generalizer): r for r in table.itertuples()}
    learn, gpr = rows[("learn", "none")], rows[("loo", "gpr")]
    assert learn.converged == 13 and learn.not_converged == 0
    assert gpr.mean_epochs <= 0.6 * learn.mean_epochs
    assert rows[("expand", "gpr")].converged == 13
