"""The ranges that depend on more than one key: the Q-filter's cutoff against the
epoch's record, the tool masses against the robot's rated payload, the
durations against the per-step buffers, task.order against the selected holes,
robot.name against its module; list items of the wrong type; render's
half-written last row of epochs.csv."""

import functools
import math
import time
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from cmpx.config import MAX_EXECUTION_STEPS, ConfigError, default_conf

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = sorted(p.stem for p in (ROOT / "configs" / "experiment").glob("*.yaml"))


BAD = [
    # (overrides, the key named, a part of the message)
    (["learner=robust", "learner.q_filter_cutoff=1e-9"], "learner.q_filter_cutoff",
     "2 pi / T = 1.571 rad/s"),
    # experiment=quick moves for 2.0 s: 2 pi / 2 = 3.14 rad/s
    (["experiment=quick", "learner=robust", "learner.q_filter_cutoff=3.1"],
     "learner.q_filter_cutoff", "T = 2 s"),
    # the shortest instance decides
    (["learner=robust", "task.durations=[4.0,0.4]"], "learner.q_filter_cutoff", "T = 0.4 s"),
    (["task.tool_masses=[1e6]"], "task.tool_masses[0]", "robot.rated_payload=7 kg"),
    (["task.tool_masses=[0.5,7.5]"], "task.tool_masses[1]", "rated payload"),
    (["task.tool_mass=8"], "task.tool_mass", "rated payload"),
    (["robot=panda", "task.tool_mass=3.5"], "task.tool_mass", "robot.rated_payload=3 kg"),
    (["robot.rated_payload=0"], "robot.rated_payload", "must be > 0"),
    (["task.durations=[1e4]"], "task.durations[0]", "10000001 steps"),
    (["task.durations=[4.0,30.01]"], "task.durations[1]", f"at most {MAX_EXECUTION_STEPS}"),
    # the bound is in steps, the memory's unit: 20 s at 2 kHz is 40,001
    (["robot.timestep=0.0005", "task.durations=[20.0]"], "task.durations[0]", "40001 steps"),
    (["task.t_hold=1e4"], "task.t_hold", "the nominal"),
    (["task.tool_masses=[[1.0,2.0]]"], "task.tool_masses[0]", "must be a number"),
    (["task.durations=[[2.0]]"], "task.durations[0]", "must be a number"),
    (["task.only=[[1]]"], "task.only[0]", "must be an integer"),
    (["experiment=quick", "task.order=[0,6]"], "task.order", "missing [12]"),
    (["experiment=quick", "task.order=[0,6,7]"], "task.order", "missing [12], [7] not selected"),
    (["task.order=[12,0]"], "task.order", "(all 13 holes)"),
    (["robot=panda", "robot.name=lwr4"], "robot.name", "must be 'panda'"),
    (["robot.module=json"], "robot.module", "defines no ROBOT"),
]


@pytest.mark.parametrize(("overrides", "key", "part"), BAD, ids=[" ".join(b[0]) for b in BAD])
def test_a_value_out_of_range_names_its_key(overrides, key, part):
    with pytest.raises(ConfigError) as exc:
        default_conf(overrides)
    assert exc.value.key == key and str(exc.value).startswith(f"{key}: ")
    assert part in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize("overrides", [
    ["experiment=quick", "learner=robust", "learner.q_filter_cutoff=3.2"],
    ["robot=panda", "task.tool_masses=[0.5,3.0]"],  # the rated payload itself
    ["task.tool_masses=[7.0]"],
    ["task.durations=[30.0]"],  # 30,001 steps
    ["experiment=quick", "task.order=[12,0,6]"],
    ["task.order=[12,11,10,9,8,7,6,5,4,3,2,1,0]"],
])
def test_the_bounds_themselves_pass(overrides):
    default_conf(overrides)


#: Experiments that choose an arm of their own (its holes, e_c, model file):
#: validated with that arm only.
OWN_ARM = {"iiwa": None}


@pytest.mark.parametrize("learner", ["default", "robust"])
@pytest.mark.parametrize(("experiment", "robot"),
                         [(e, r) for e in (None, *EXPERIMENTS)
                          for r in ([OWN_ARM[e]] if e in OWN_ARM else ["lwr4", "panda"])])
def test_the_shipped_configs_validate(experiment, learner, robot):
    chosen = [] if experiment is None else [f"experiment={experiment}"]
    arm = [] if robot is None else [f"robot={robot}"]
    conf = default_conf([*chosen, f"learner={learner}", *arm])
    assert max(conf.task.masses) <= conf.robot.rated_payload


def test_the_rated_payloads_are_the_datasheets():
    assert default_conf([]).robot.rated_payload == 7.0  # KUKA LWR 4+
    assert default_conf(["robot=panda"]).robot.rated_payload == 3.0  # Franka Emika Panda


def test_the_cutoff_bound_explains_the_crash_and_keeps_a_ramp():
    """sosfiltfilt's initial state solves (I - A) zi = B, singular once a
    section's a(1) ~ (cutoff dt)^2 rounds to 0: below sqrt(eps / 2) / dt. At the
    validated minimum 2 pi / T the filter still passes a ramp."""
    from cmpx.qfilter import zero_phase_lowpass

    dt, T = 1e-3, 4.0
    t = np.arange(round(T / dt) + 1) * dt
    ramp = (0.3 + t)[None, :, None]
    singular = math.sqrt(np.finfo(float).eps / 2) / dt  # 1.05e-5 rad/s
    with pytest.raises(np.linalg.LinAlgError, match="Singular"):
        zero_phase_lowpass(ramp, 0.9 * singular, 2, dt, axis=1)
    lowest = 2 * math.pi / T
    kept = zero_phase_lowpass(ramp, lowest, 2, dt, axis=1)
    assert np.abs(kept - ramp).max() < 1e-3 * ramp.max()
    lost = zero_phase_lowpass(ramp, 1.0 / T, 2, dt, axis=1)  # cutoff T = 1
    assert np.abs(lost - ramp).max() > 0.3 * ramp.max()
    assert lowest > 1e4 * singular


@functools.cache
def _quick_config() -> str:
    """The .hydra/config.yaml of a ``cmpx learn experiment=quick`` run."""
    return OmegaConf.to_yaml(OmegaConf.structured(default_conf(["experiment=quick"])))


def _run_dir(tmp_path: Path, rows: list[str], partial: str) -> Path:
    from cmpx.output.tables import EPOCH_COLUMNS

    run = tmp_path / "run"
    (run / ".hydra").mkdir(parents=True)
    (run / ".hydra" / "config.yaml").write_text(_quick_config())
    text = ",".join(EPOCH_COLUMNS) + "\r\n" + "".join(r + "\r\n" for r in rows) + partial
    (run / "epochs.csv").write_text(text, newline="")
    return run


ROW = "learn,0,6,0.55,0.0,1.5,2.0,{epoch},{e_p},11.8,False,9.0,20.0,900.0,130.0,39.0,0,False,"


@pytest.mark.parametrize("partial", [
    "loo,0,6,0.55,0.0,1.5,2.0,1,5.2",  # parses: a first loo row would make loo the run's
    "learn,0,6,0.55,0.0,1.5,2.0,4",  # cut before e_p
])
def test_render_leaves_out_a_half_written_last_row(tmp_path, caplog, partial):
    from cmpx.render.source import Instance, open_run

    run = _run_dir(tmp_path, [ROW.format(epoch=k, e_p=30.0 - k) for k in (1, 2, 3)], partial)
    with caplog.at_level("WARNING", logger="cmpx"):
        source = open_run(run)
    assert source.protocol == "learn"
    assert source.pick(Instance(6, 1.5, 2.0), "last") == 3
    said = [r.getMessage() for r in caplog.records]
    assert len(said) == 1 and "epochs.csv ends in a half-written row, left out" in said[0]
    assert "\n" not in said[0]


def test_render_reads_whole_rows_without_a_word(tmp_path, caplog):
    from cmpx.render.source import Instance, open_run

    whole = _run_dir(tmp_path, [ROW.format(epoch=k, e_p=30.0 - k) for k in (1, 2)], "")
    with caplog.at_level("WARNING", logger="cmpx"):
        assert open_run(whole).pick(Instance(6, 1.5, 2.0), "last") == 2
    assert caplog.records == []


def test_bad_command_lines_exit_2_with_one_line_and_no_output(cmpx):
    for args, key in [
        (["learn", "learner=robust", "learner.q_filter_cutoff=1e-9"], "learner.q_filter_cutoff"),
        (["learn", "task.tool_masses=[1e6]"], "task.tool_masses[0]"),
        (["learn", "task.durations=[1e4]"], "task.durations[0]"),
        # a list item of the wrong type (task.durations=[[2.0]] takes the same check:
        # test_a_value_out_of_range_names_its_key)
        (["learn", "task.tool_masses=[[1.0,2.0]]"], "task.tool_masses[0]"),
        (["expand", "experiment=quick", "task.order=[0,6]"], "task.order"),
        (["learn", "robot=panda", "robot.name=lwr4"], "robot.name"),
    ]:
        start = time.monotonic()
        done = cmpx(*args)
        took = time.monotonic() - start
        lines = done.stderr.strip().splitlines()
        assert done.returncode == 2, (args, done.stderr)
        assert len(lines) == 1 and f": {key}: " in lines[0], (args, lines)
        assert list(cmpx.cwd.iterdir()) == [], args  # no output directory
        assert took < 10, (args, took)
