"""``AnimationOptions``: what ``animate`` renders and how."""

from __future__ import annotations

import dataclasses

from ..errors import field_error

BACKENDS = ("auto", "mujoco", "matplotlib")
"""Renderers: 'mujoco' (MuJoCo's offscreen renderer, EGL or OSMesa), 'matplotlib' (3-D line
drawing, always available), 'auto' (MuJoCo where an OpenGL context opens, else matplotlib)."""

FORMATS = (".gif", ".mp4")
"""Video files ``animate`` writes (by the file name's suffix)."""


@dataclasses.dataclass(frozen=True)
class AnimationOptions:
    """Options of ``animate`` (every field has a default)."""

    fps: float = 25.0
    """Frames per second of the video."""
    duration: float | None = None
    """Playing time of the video (s); None: real time (the motion's own duration)."""
    width: int = 640
    """Frame width (pixels)."""
    height: int = 480
    """Frame height (pixels)."""
    backend: str = "auto"
    """Renderer, one of ``BACKENDS``."""
    replay: bool = False
    """Cups as simulated by the MuJoCo verification replay (free cups on the tray) instead of
    rigidly attached; the video then also shows the settle phase before and the rest after."""
    settle: float = 0.2
    """With ``replay``: rest at the start pose before the motion (s)."""
    tail: float = 0.5
    """With ``replay``: rest at the goal pose after the motion (s)."""
    rigid_arm: bool = False
    """With ``replay`` of a scenario with a ``[compliance]`` table: replay on the rigid arm
    (default: the flexible arm, the links driven through the joint springs by the planned motor
    motion, the arm drawn at its link angles)."""

    def validate(self) -> "AnimationOptions":
        """Return self, or raise a ``ScenarioError`` naming the first bad field."""
        if not (self.fps > 0 and self.fps <= 240):
            raise field_error("fps", self.fps, "a number of frames per second in (0, 240]")
        if self.duration is not None and not self.duration > 0:
            raise field_error("duration", self.duration, "a playing time > 0 s, or None for real time")
        for name in ("width", "height"):
            v = getattr(self, name)
            if not (isinstance(v, int) and 16 <= v <= 4096):
                raise field_error(name, v, "an integer number of pixels in [16, 4096]")
        if self.backend not in BACKENDS:
            raise field_error("backend", self.backend, f"one of {BACKENDS}")
        if self.settle < 0 or self.tail < 0:
            raise field_error("settle/tail", (self.settle, self.tail), "rest times >= 0 s")
        return self
