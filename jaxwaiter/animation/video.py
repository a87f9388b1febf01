"""Writing frames (uint8 RGB arrays [H, W, 3]) to a video file: .gif through Pillow, .mp4
through the ``ffmpeg`` program."""

from __future__ import annotations

import os
import shutil
import subprocess
from typing import Iterable

import numpy as np

from ..errors import JaxwaiterError, field_error
from .options import FORMATS


def video_format(path: str) -> str:
    """The format ('.gif' or '.mp4') of an output file name; raises for any other, and for .mp4
    where no ffmpeg is on PATH (before anything is rendered)."""
    ext = os.path.splitext(path)[1].lower()
    if ext not in FORMATS:
        raise field_error("out", path, f"a video file name ending in one of {FORMATS}")
    if ext == ".mp4" and shutil.which("ffmpeg") is None:
        raise JaxwaiterError(f"out = {path!r} needs the ffmpeg program for .mp4, which is not on PATH: install ffmpeg or write a .gif")
    return ext


def stamp(frame: np.ndarray, text: str) -> np.ndarray:
    """``frame`` with ``text`` written in its top left corner."""
    from PIL import Image, ImageDraw, ImageFont

    img = Image.fromarray(np.asarray(frame, dtype=np.uint8))
    size = max(10, img.height // 24)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: one fixed size
        font = ImageFont.load_default()
    ImageDraw.Draw(img).text((size // 2, size // 3), text, fill=(20, 20, 20), font=font)
    return np.asarray(img)


def time_label(t: float, step: float) -> str:
    """'t = 0.60 s' with enough decimals to tell frames ``step`` s apart."""
    decimals = max(2, int(np.ceil(-np.log10(step)))) if step > 0 else 2
    return f"t = {t:.{decimals}f} s"


def write_video(frames: Iterable[np.ndarray], path: str, fps: float) -> int:
    """Write ``frames`` to ``path`` (format by its suffix); returns the number of frames."""
    ext = video_format(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    return _write_gif(frames, path, fps) if ext == ".gif" else _write_mp4(frames, path, fps)


def _write_gif(frames, path: str, fps: float) -> int:
    from PIL import Image

    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    if not images:
        raise field_error("frames", 0, "at least one frame")
    images[0].save(path, save_all=True, append_images=images[1:], duration=max(10, int(round(1000.0 / fps))), loop=0, optimize=False)
    return len(images)


def _write_mp4(frames, path: str, fps: float) -> int:
    proc = None
    n = 0
    try:
        for f in frames:
            f = np.ascontiguousarray(f, dtype=np.uint8)
            if proc is None:
                h, w = f.shape[:2]
                proc = subprocess.Popen(
                    ["ffmpeg", "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}", "-r", f"{fps:g}",
                     "-i", "-", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-pix_fmt", "yuv420p", path],
                    stdin=subprocess.PIPE, stderr=subprocess.PIPE,
                )
            proc.stdin.write(f.tobytes())
            n += 1
    finally:
        if proc is not None:
            proc.stdin.close()
            err = proc.stderr.read().decode(errors="replace").strip()
            if proc.wait() != 0:
                raise JaxwaiterError(f"out = {path!r} could not be written: ffmpeg failed ({err.splitlines()[-1] if err else 'no message'}); write a .gif")
    if n == 0:
        raise field_error("frames", 0, "at least one frame")
    return n
