"""``cmpx render``: one execution of a run as a video, with the tip's paths and e_p."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np

from cmpx.config import CmpxConf
from cmpx.render.source import Run, load_execution, open_run

log = logging.getLogger("cmpx")


def check(conf: CmpxConf) -> tuple[Run, int]:
    """The run and the epoch number ``render`` asks for; bad input raises.

    Parameters
    ----------
    conf : CmpxConf
        ``render.run``, ``render.hole``, ``render.epoch``.

    Returns
    -------
    run : Run
    epoch : int

    Raises
    ------
    cmpx.commands.InputError
        A missing run directory, a hole or an epoch not in the run.
    """
    run = open_run(conf.render.run)
    return run, run.pick(conf.render.hole, conf.render.epoch)


def run(conf: CmpxConf, out_dir: Path) -> None:
    from cmpx.render import video
    from cmpx.sim.scene import arm_indices, build_scene

    rc = conf.render
    started = time.perf_counter()
    source, epoch = check(conf)
    hole = rc.hole
    traj = load_execution(source, hole, epoch)
    task = source.conf.task
    xy = task.holes[hole]
    spec = build_scene(source.conf.robot, task, hole_xy=xy, start_keyframe=False)
    model = video.prepare_spec(spec, rc.width, rc.height).compile()
    at = video.frame_times(traj.t, rc.fps)
    q = video.interpolate(traj.t, traj.q, at)
    actual = video.interpolate(traj.t, traj.actual, at)
    e_p = source.epochs[hole][epoch]
    e_c = source.conf.learner.e_c
    captions = [f"hole {hole} at ({xy[0]:.2f}, {xy[1]:.2f}) m, epoch {epoch}\n"
                f"e_p = {e_p:.2f} (e_c {e_c:g})\n"
                f"t = {t:.2f} s   green: desired, red: actual tip" for t in at]
    # Aimed between the start and the hole's top: the whole movement in view.
    lookat = (np.asarray(task.start) + np.array([xy[0], xy[1], task.hole_top_z])) / 2
    camera = video.Camera(lookat=tuple(lookat), distance=rc.distance, azimuth=rc.azimuth,
                          elevation=rc.elevation)
    loaded = time.perf_counter()
    frames = video.render_frames(model, arm_indices(model)[0], q, traj.desired, actual,
                                 camera, rc.width, rc.height, captions)
    drawn = time.perf_counter()
    path = video.write_video(out_dir / f"hole{hole}_epoch{epoch}.{rc.format}", frames, rc.fps)
    done = time.perf_counter()
    log.info("render: hole %d epoch %d of %s (%s run) from %s: %d frames at %g fps; "
             "loading %.1f s, drawing %.1f s (%.1f ms a frame), writing %.1f s", hole, epoch,
             source.path, source.protocol, traj.source, len(frames), rc.fps,
             loaded - started, drawn - loaded, 1e3 * (drawn - loaded) / max(1, len(frames)),
             done - drawn)
    print(f"{path} ({len(frames)} frames, {np.ptp(at):.2f} s at {rc.fps:g} fps, "
          f"execution from the {'MCAP log' if traj.source == 'mcap' else 'new simulation'}; "
          f"{done - started:.1f} s)")
