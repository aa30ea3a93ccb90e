"""``cmpx render``: one execution of a run as a video, with the tip's paths and e_p."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np

from cmpx.config import CmpxConf
from cmpx.render.source import Instance, Run, describe, load_execution, open_run

log = logging.getLogger("cmpx")


def check(conf: CmpxConf) -> tuple[Run, Instance, int]:
    """The run, the task instance and the epoch number ``render`` asks for; bad
    input raises.

    Parameters
    ----------
    conf : CmpxConf
        ``render.run``, ``render.hole``, ``render.tool_mass``,
        ``render.duration``, ``render.epoch``.

    Returns
    -------
    run : Run
    instance : Instance
    epoch : int

    Raises
    ------
    cmpx.commands.InputError
        A missing run directory; a hole, a tool mass, a duration or an epoch
        not in the run; no tool mass (duration) given for a run of several.
    """
    rc = conf.render
    run = open_run(rc.run)
    instance = run.instance(rc.hole, rc.tool_mass, rc.duration)
    return run, instance, run.pick(instance, rc.epoch)


def video_name(run: Run, instance: Instance, epoch: int, fmt: str) -> str:
    """``hole<k>_epoch<n>.<fmt>``, with ``_m<kg>`` and ``_d<s>`` after the hole
    when the run has several tool masses or durations (``hole3_m2.5_epoch4.mp4``)."""
    masses, durations = run.several
    return (f"hole{instance.hole}" + (f"_m{instance.tool_mass:g}" if masses else "")
            + (f"_d{instance.duration:g}" if durations else "") + f"_epoch{epoch}.{fmt}")


def captions(run: Run, instance: Instance, epoch: int, at: np.ndarray) -> list[str]:
    """Each frame's caption: the hole (with the tool mass and the duration when the
    run has several), the epoch, its e_p against e_c, and the time ``at`` [s]."""
    masses, durations = run.several
    task = run.conf.task
    where = ", ".join(f"{v:.2f}" for v in task.positions[instance.hole])
    what = (f", {instance.tool_mass:g} kg tool" if masses else "") + (
        f", {instance.duration:g} s movement" if durations else "")
    e_p = run.epochs[instance][epoch]
    # The threshold the instance learned against (scaled with its duration).
    e_c = run.conf.learner.e_c * _steps_ratio(run, instance)
    return [f"{task.instance_noun} {instance.hole} at ({where}) m{what}, epoch {epoch}\n"
            f"e_p = {e_p:.2f} (e_c {e_c:g})\n"
            f"t = {t:.2f} s   green: desired, red: actual tip" for t in at]


def _steps_ratio(run: Run, instance: Instance) -> float:
    """I / I_0 of :meth:`cmpx.learner.Setup.e_c_of`: exactly 1 at the nominal duration."""
    from cmpx.layout import steps_of

    dt = run.conf.robot.timestep
    return steps_of(instance.duration, dt) / steps_of(run.conf.task.nominal_duration, dt)


def instance_point(model, task, position: np.ndarray) -> np.ndarray:
    """Where an instance is in 3D [m]: its position when that is (x, y, z) (a
    goal), else its (x, y) at the height of the task's depth site in ``model``
    (compiled at it: the hole's top), else at the start's height.

    Parameters
    ----------
    model : mujoco.MjModel
        The scene compiled at ``position``.
    task : TaskConf
        The run's ``task`` section.
    position : ndarray, shape (D,)
        The instance's position [m].
    """
    import mujoco

    from cmpx.task_model import find_task

    if len(position) == 3:
        return position
    site = find_task(task).scene.depth_site_id(model)
    if site < 0:
        return np.array([*position[:2], task.start[2]])
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    return np.array([*position[:2], data.site_xpos[site][2]])


def run(conf: CmpxConf, out_dir: Path) -> None:
    from cmpx.render import video
    from cmpx.sim.scene import arm_indices, build_scene

    rc = conf.render
    started = time.perf_counter()
    source, instance, epoch = check(conf)
    hole = instance.hole
    traj = load_execution(source, instance, epoch)
    task = source.conf.task
    position = np.asarray(task.positions[hole], dtype=float)
    spec = build_scene(source.conf.robot, task, at=position, start_keyframe=False)
    model = video.prepare_spec(spec, rc.width, rc.height).compile()
    at = video.frame_times(traj.t, rc.fps)
    q = video.interpolate(traj.t, traj.q, at)
    actual = video.interpolate(traj.t, traj.actual, at)
    # Aimed between the start and the instance (the hole's top, the goal): the
    # whole movement in view.
    lookat = (np.asarray(task.start) + instance_point(model, task, position)) / 2
    camera = video.Camera(lookat=tuple(lookat), distance=rc.distance, azimuth=rc.azimuth,
                          elevation=rc.elevation)
    loaded = time.perf_counter()
    frames = video.render_frames(model, arm_indices(model)[0], q, traj.desired, actual,
                                 camera, rc.width, rc.height,
                                 captions(source, instance, epoch, at))
    drawn = time.perf_counter()
    path = video.write_video(out_dir / video_name(source, instance, epoch, rc.format), frames,
                             rc.fps)
    done = time.perf_counter()
    log.info("render: hole %d%s epoch %d of %s (%s run) from %s: %d frames at %g fps; "
             "loading %.1f s, drawing %.1f s (%.1f ms a frame), writing %.1f s", hole,
             describe(source, instance), epoch,
             source.path, source.protocol, traj.source, len(frames), rc.fps,
             loaded - started, drawn - loaded, 1e3 * (drawn - loaded) / max(1, len(frames)),
             done - drawn)
    print(f"{path} ({len(frames)} frames, {np.ptp(at):.2f} s at {rc.fps:g} fps, "
          f"execution from the {'MCAP log' if traj.source == 'mcap' else 'new simulation'}; "
          f"{done - started:.1f} s)")
