"""``animate``: a video of a solved motion (robot, tray and cups in 3-D)."""

from __future__ import annotations

import dataclasses

from .motion import frame_times, motion
from .options import AnimationOptions
from .video import stamp, time_label, video_format, write_video


@dataclasses.dataclass(frozen=True)
class Animation:
    """What ``animate`` wrote."""

    path: str
    """The video file."""
    frames: int
    """Number of frames."""
    seconds: float
    """Playing time (s)."""
    backend: str
    """The renderer that drew it ('mujoco' or 'matplotlib')."""
    fallback_reason: str = ""
    """With backend 'auto': why MuJoCo's renderer was not used (empty if it was)."""
    flexible_arm: bool = False
    """Whether it shows the replay on the flexible arm (a ``[compliance]`` table, ``replay``)."""


def animate(scenario, solution, out: str, options: AnimationOptions | None = None) -> Animation:
    """Write a video of ``solution`` to ``out`` (.gif, or .mp4 where ffmpeg is installed).

    The arm is drawn as links between its joint centres (jaxwaiter's forward kinematics of the
    solution's exact piecewise-cubic q(t)), the tray as its extent, the cups as cylinders of
    radius r0 and height 2 h_c: carried rigidly, or with ``options.replay`` as simulated in the
    MuJoCo verification replay (on a scenario with a ``[compliance]`` table the replay on the
    flexible arm, the arm at its link angles, unless ``options.rigid_arm``). See ``AnimationOptions`` for frame rate, size and renderer."""
    opts = (options or AnimationOptions()).validate()
    video_format(out)
    t_e = float(solution.t_e)
    times, seconds = frame_times(t_e, opts)
    flexible = opts.replay and scenario.compliance is not None and not opts.rigid_arm
    m = motion(scenario, solution, times, replay=opts.replay, settle=opts.settle, tail=opts.tail, flexible=flexible)
    reason = ""
    title = f"{scenario.name}: t_e = {t_e:.3f} s" + (", MuJoCo replay" + (" (flexible arm)" if flexible else "") if opts.replay else "")
    if opts.backend in ("auto", "mujoco"):
        from . import mujoco_render

        step = float(times[1] - times[0])
        try:
            frames = [stamp(fr, f"{title}   {time_label(t, step)}") for fr, t in zip(mujoco_render.frames(m, scenario, opts.width, opts.height), times)]
        except mujoco_render.RendererUnavailable as exc:
            if opts.backend == "mujoco":
                raise
            reason = str(exc)
        else:
            return Animation(out, write_video(frames, out, opts.fps), seconds, "mujoco", flexible_arm=flexible)
    from . import matplotlib_render

    n = write_video(matplotlib_render.frames(m, opts.width, opts.height, title), out, opts.fps)
    return Animation(out, n, seconds, "matplotlib", reason, flexible_arm=flexible)
