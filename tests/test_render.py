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
from cmpx.render.source import from_mcap, open_run, resimulate

#: A short run: one hole, two epochs (e_c never met), a 0.6 s movement.
RUN = ("experiment=quick", "task.only=[6]", "learner.max_epochs=2", "learner.e_c=0.001",
       "task.t_approach=0.3", "task.t_insert=0.2", "task.t_hold=0.1")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A learn run made in this process, with the composed config where Hydra saves it."""
    from omegaconf import OmegaConf

    from cmpx.commands import COMMANDS
    from cmpx.config import default_conf

    out = tmp_path_factory.mktemp("render_run")
    conf = default_conf(RUN)
    COMMANDS["learn"].run(conf, out)
    (out / ".hydra").mkdir()
    OmegaConf.save(OmegaConf.structured(conf), out / ".hydra" / "config.yaml")
    return out


@pytest.fixture(scope="module")
def gl():
    """Skip unless mujoco.Renderer can make an OpenGL context."""
    import mujoco

    try:
        mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 8, 8).close()
    except Exception as exc:  # whatever the backend raises
        pytest.skip(f"no OpenGL context (MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}; install "
                    f"libegl-mesa0 or libosmesa6): {exc}")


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
    t = from_mcap(open_run(run), 6, 2).t  # the logged steps: 0 .. 0.6 s
    assert frames.shape == (int(np.floor((t[-1] - t[0]) * fps + 1e-9)) + 1, height, width, 3)
    assert frames.shape[0] == 13
    # The arm moves: the first and the last frame differ; the caption box is white.
    assert np.abs(frames[0].astype(int) - frames[-1]).mean() > 1.0
    assert frames[0, 4:8, 4:40].mean() > 200
    assert not list(out.glob(".*partial*"))


def test_the_execution_simulated_again_is_the_logged_one(run):
    """With no log the execution is simulated again from the run's config: the same
    joint positions and tip paths as its MCAP log holds, to the bit."""
    source = open_run(run)
    for epoch in (1, 2):
        logged, again = from_mcap(source, 6, epoch), resimulate(source, 6, epoch)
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
    assert from_mcap(source, 6, 1) is None
    assert source.protocol == "learn" and sorted(source.epochs[6]) == [1, 2]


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
