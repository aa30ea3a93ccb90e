"""``cmpx render`` (cmpx/commands/render.py, cmpx/render/): the execution from the
MCAP log or simulated again, the video's frames, bad input before any output.

The drawing needs an OpenGL context (headless EGL or OSMesa); where none can be
made those tests skip and say why, the rest run regardless.
"""

import os

import numpy as np
import pytest

import cmpx.render  # noqa: F401  -- chooses MUJOCO_GL before mujoco is imported
from cmpx.cli import main
from cmpx.render.source import Instance, Run, from_mcap, open_run, resimulate

#: A short run: one hole, two epochs (e_c never met), a 0.6 s movement.
RUN = ("experiment=quick", "task.only=[6]", "learner.max_epochs=2", "learner.e_c=0.001",
       "task.t_approach=0.3", "task.t_insert=0.2", "task.t_hold=0.1")
#: Hole 0 at two tool masses and two durations (four instances, two batches), the
#: log at 20 Hz.
INSTANCES = ("experiment=quick", "task.only=[0]", "task.tool_masses=[0.5,2.5]",
             "task.durations=[0.6,0.8]", "learner.max_epochs=2", "learner.e_c=0.001",
             "task.t_approach=0.3", "task.t_insert=0.2", "task.t_hold=0.1", "log.rate_hz=20")


def _make_run(out, overrides, command="learn"):
    """Run ``command`` in this process and save its composed config where Hydra would."""
    from omegaconf import OmegaConf

    from cmpx.commands import COMMANDS
    from cmpx.config import default_conf

    conf = default_conf(overrides, command=command)
    COMMANDS[command].run(conf, out)
    (out / ".hydra").mkdir(exist_ok=True)  # cmpx.run records it too
    OmegaConf.save(OmegaConf.structured(conf), out / ".hydra" / "config.yaml")
    return out


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A learn run made in this process, with the composed config where Hydra saves it."""
    return _make_run(tmp_path_factory.mktemp("render_run"), RUN)


@pytest.fixture(scope="module")
def instances_run(tmp_path_factory):
    """A learn run of one hole at two tool masses and two durations."""
    return _make_run(tmp_path_factory.mktemp("render_instances"), INSTANCES)


@pytest.fixture(scope="module")
def gl():
    """Skip unless mujoco.Renderer can make an OpenGL context."""
    import mujoco

    try:
        mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 8, 8).close()
    except Exception as exc:  # whatever the backend raises
        pytest.skip(f"no OpenGL context (MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}; install "
                    f"libegl-mesa0 or libosmesa6): {exc}")


@pytest.mark.slow
def test_the_mp4_has_a_frame_per_tick_of_the_execution(run, gl, tmp_path, capsys):
    import imageio.v3 as iio

    from cmpx.commands import COMMANDS
    from cmpx.config import default_conf

    out = tmp_path / "video"
    out.mkdir()
    fps, width, height = 20, 160, 128
    conf = default_conf([f"render.run={run}", "render.hole=6", "render.epoch=last",
                         f"render.fps={fps}", f"render.width={width}",
                         f"render.height={height}"], command="render")
    COMMANDS["render"].run(conf, out)
    video = out / "hole6_epoch2.mp4"
    printed = capsys.readouterr().out
    assert "from the MCAP log" in printed and str(video) in printed
    frames = iio.imread(video, index=None)
    t = from_mcap(open_run(run), Instance(6, 1.5, 0.6), 2).t  # the logged steps: 0 .. 0.6 s
    assert frames.shape == (int(np.floor((t[-1] - t[0]) * fps + 1e-9)) + 1, height, width, 3)
    assert frames.shape[0] == 13
    # The arm moves: the first and the last frame differ; the caption box is white.
    assert np.abs(frames[0].astype(int) - frames[-1]).mean() > 1.0
    assert frames[0, 4:8, 4:40].mean() > 200
    assert not list(out.glob(".*partial*"))


def test_the_execution_simulated_again_is_the_logged_one(run):
    """With no log the execution is simulated again from the run's config: the same
    joint positions and tip paths as its MCAP log holds, to the bit (one
    computation: the same setup, the instance learned again from the same TP)."""
    source = open_run(run)
    instance = source.instance(6)
    for epoch in (1, 2):
        logged, again = from_mcap(source, instance, epoch), resimulate(source, instance, epoch)
        assert logged.source == "mcap" and again.source == "simulated"
        np.testing.assert_array_equal(again.t, logged.t)
        np.testing.assert_array_equal(again.q, logged.q)
        np.testing.assert_array_equal(again.actual, logged.actual)
        np.testing.assert_array_equal(again.desired, logged.desired)


def test_a_run_without_its_log_is_simulated(run, tmp_path):
    """No run.mcap (log.mcap=false, or deleted): the config and epochs.csv are enough."""
    import shutil

    copy = tmp_path / "nolog"
    shutil.copytree(run, copy, ignore=shutil.ignore_patterns("*.mcap"))
    source = open_run(copy)
    assert from_mcap(source, source.instance(6), 1) is None
    assert source.protocol == "learn" and sorted(source.epochs[source.instance(6)]) == [1, 2]


@pytest.mark.parametrize("args, named", [
    (("render.run={missing}",), "render.run={missing}: no such run directory"),
    (("render.run={run}", "render.hole=3"), "render.hole=3: not in the run"),
    (("render.run={run}", "render.hole=6", "render.epoch=3"),
     "render.epoch=3: hole 6 ran epochs 1..2"),
])
def test_bad_input_exits_2_with_one_line_and_no_output(args, named, run, tmp_path, capsys,
                                                       monkeypatch):
    monkeypatch.chdir(tmp_path)
    fill = {"run": run, "missing": tmp_path / "no-such-run"}
    assert main(["render", *(a.format(**fill) for a in args)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and named.format(**fill) in err, err
    assert not (tmp_path / "results").exists()


def test_a_single_instance_run_keeps_its_names(run):
    """One tool mass and one duration: null picks them, and the file name and the
    caption say nothing of either (as before the instances existed)."""
    from cmpx.commands.render import captions, video_name

    source = open_run(run)
    instance = source.instance(6)
    assert instance == Instance(6, 1.5, source.conf.task.nominal_duration)
    assert video_name(source, instance, 2, "mp4") == "hole6_epoch2.mp4"
    (caption,) = captions(source, instance, 2, np.array([0.25]))
    assert caption.splitlines() == ["hole 6 at (0.55, 0.00) m, epoch 2",
                                    f"e_p = {source.epochs[instance][2]:.2f} (e_c 0.001)",
                                    "t = 0.25 s   green: desired, red: actual tip"]


@pytest.mark.parametrize("args, named", [
    (("render.duration=0.6",),
     "render.tool_mass: the run {run} has several (0.5, 2.5 kg); give one"),
    (("render.tool_mass=2.5",),
     "render.duration: the run {run} has several (0.6, 0.8 s); give one"),
    (("render.tool_mass=1.5", "render.duration=0.6"),
     "render.tool_mass=1.5: not one of the run's (0.5, 2.5 kg)"),
    (("render.tool_mass=2.5", "render.duration=1.2"),
     "render.duration=1.2: not one of the run's (0.6, 0.8 s)"),
    (("render.tool_mass=2.5", "render.duration=0.8", "render.epoch=3"),
     "render.epoch=3: hole 0 at 2.5 kg of 0.8 s ran epochs 1..2"),
])
def test_a_run_of_several_instances_needs_the_one_to_draw(args, named, instances_run, tmp_path,
                                                          capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["render", f"render.run={instances_run}", "render.hole=0", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and named.format(run=instances_run) in err, err
    assert not (tmp_path / "results").exists()


def test_the_instance_asked_for_is_the_one_loaded(instances_run):
    """Each instance's own epochs, its own logged execution (at its duration), and
    the same execution when simulated again; the others' differ from it."""
    import csv

    from cmpx.commands.render import captions, video_name

    source = open_run(instances_run)
    with open(instances_run / "epochs.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    heavy_long = source.instance(0, 2.5, 0.8)
    assert source.epochs[heavy_long] == {
        int(r["epoch"]): float(r["e_p"]) for r in rows
        if float(r["tool_mass"]) == 2.5 and float(r["duration"]) == 0.8}
    loaded = {(m, d): from_mcap(source, source.instance(0, m, d), 2)
              for m in (0.5, 2.5) for d in (0.6, 0.8)}
    for (_, d), traj in loaded.items():
        assert traj.source == "mcap" and traj.t[-1] == pytest.approx(d, abs=1e-9)
    assert np.abs(loaded[2.5, 0.6].actual - loaded[0.5, 0.6].actual).max() > 1e-3
    assert np.abs(loaded[2.5, 0.8].actual - loaded[0.5, 0.8].actual).max() > 1e-3
    # Simulated again, by the learner's own instance layout: the logged bits. One
    # computation, in a batch of one instead of two: the scene compiled at the first
    # mass either way, the other mass set at run time either way (the compiled mass
    # set to itself in the logged batch, set_const on unchanged inputs), and the
    # batch does not enter a simulation's arithmetic (test_simulation's
    # test_batched_runs_are_bit_identical_to_each_hole_alone).
    for m, d in ((2.5, 0.6), (0.5, 0.8)):
        again = resimulate(source, source.instance(0, m, d), 2)
        np.testing.assert_array_equal(again.t, loaded[m, d].t)
        np.testing.assert_array_equal(again.q, loaded[m, d].q)
        np.testing.assert_array_equal(again.actual, loaded[m, d].actual)
        np.testing.assert_array_equal(again.desired, loaded[m, d].desired)
    assert video_name(source, heavy_long, 2, "gif") == "hole0_m2.5_d0.8_epoch2.gif"
    first = captions(source, heavy_long, 2, np.array([0.0]))[0].splitlines()
    assert first[0] == "hole 0 at (0.45, 0.00) m, 2.5 kg tool, 0.8 s movement, epoch 2"
    # e_c as the table has it: scaled with the instance's steps.
    e_c = next(float(r["e_c"]) for r in rows if float(r["duration"]) == 0.8)
    assert first[1] == f"e_p = {source.epochs[heavy_long][2]:.2f} (e_c {e_c:g})"


def test_last_is_the_instances_own_last_epoch(run):
    """"last" is the last epoch of the instance asked for, not of its hole."""
    conf = open_run(run).conf
    conf.task.tool_masses = [0.5, 2.5]
    light, heavy = Instance(0, 0.5, 0.6), Instance(0, 2.5, 0.6)
    source = Run(path=run, conf=conf, protocol="learn",
                 epochs={light: {1: 3.0}, heavy: {1: 9.0, 2: 5.0, 3: 2.0}})
    assert source.pick(light, "last") == 1 and source.pick(heavy, "last") == 3
    assert source.instance(0, 2.5, 0.6) == heavy
    assert [source.index_of(i) for i in (light, heavy)] == [0, len(conf.task.holes)]


@pytest.mark.slow
@pytest.mark.parametrize("command", ["loo", "expand"])
def test_a_database_protocols_instance_simulated_again(command, tmp_path):
    """loo and expand at two masses: the initial TP comes from the run's database at
    the query (x, y, tool_mass) the protocol used, so simulating an instance
    again gives its logged execution."""
    out = _make_run(tmp_path / command, (
        "experiment=quick", "task.only=[0,6]", "task.tool_masses=[0.5,2.5]",
        "learner.max_epochs=2", "learner.e_c=100", "database.gpr_restarts=0",
        "task.t_approach=0.3", "task.t_insert=0.2", "task.t_hold=0.1", "log.rate_hz=20"),
        command)
    source = open_run(out)
    assert source.protocol == command
    # expand's last instance starts from the three learned before it.
    for instance in (source.instance(6, 2.5), source.instance(0, 0.5)):
        logged, again = from_mcap(source, instance, 1), resimulate(source, instance, 1)
        np.testing.assert_array_equal(again.q, logged.q)
        np.testing.assert_array_equal(again.actual, logged.actual)


@pytest.mark.slow
def test_the_video_of_one_instance(instances_run, gl, tmp_path):
    """The file is named after the instance and holds a frame per tick of its own
    duration (0.8 s at 10 fps: 9 frames)."""
    import imageio.v3 as iio

    from cmpx.commands import COMMANDS
    from cmpx.config import default_conf

    conf = default_conf([f"render.run={instances_run}", "render.hole=0",
                         "render.tool_mass=2.5", "render.duration=0.8", "render.fps=10",
                         "render.width=64", "render.height=48", "render.format=gif"],
                        command="render")
    COMMANDS["render"].run(conf, tmp_path)
    assert [p.name for p in tmp_path.glob("*.gif")] == ["hole0_m2.5_d0.8_epoch2.gif"]
    assert iio.imread(tmp_path / "hole0_m2.5_d0.8_epoch2.gif", index=None).shape[0] == 9
