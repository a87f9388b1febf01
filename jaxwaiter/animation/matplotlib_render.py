"""The matplotlib renderer (always available): the arm as line segments between its joint
centres, the tray as a rectangle, the cups as cylinders, the scenario's obstacles as
translucent spheres, capsules and boxes (artist gid ``obstacle:<name>``), in a fixed 3-D view
of the whole arm and, with cups, a second view that follows the tray."""

from __future__ import annotations

from typing import Iterator

import numpy as np

from .motion import Motion, ObstacleGeom, scene_points
from .style import CUP_RGBA, OBSTACLE_RGBA
from .video import time_label

_SIDES = 16
"""Facets around a drawn cup."""


def _cylinder_faces(com, rot, r0, h_c) -> list[np.ndarray]:
    """Side quads and the top of a cup (2 h_c tall, radius r0) as [m, 3] polygons."""
    ang = np.linspace(0.0, 2.0 * np.pi, _SIDES + 1)
    ring = np.stack([r0 * np.cos(ang), r0 * np.sin(ang), np.zeros_like(ang)], axis=-1)
    foot = com - rot[:, 2] * h_c
    bottom = foot + ring @ rot.T
    top = bottom + rot[:, 2] * (2.0 * h_c)
    sides = [np.array([bottom[i], bottom[i + 1], top[i + 1], top[i]]) for i in range(_SIDES)]
    return sides + [top[:-1]]


def _sphere_cap(r: float, z0: float, lat0: float, lat1: float) -> np.ndarray:
    """[rings + 1, sides + 1, 3] points of a sphere zone of radius r centred at (0, 0, z0),
    latitudes lat0..lat1 (rad)."""
    lat = np.linspace(lat0, lat1, 5)[:, None]
    lon = np.linspace(0.0, 2.0 * np.pi, _SIDES + 1)[None, :]
    return np.stack([r * np.cos(lat) * np.cos(lon), r * np.cos(lat) * np.sin(lon), z0 + r * np.sin(lat) + 0.0 * lon], axis=-1)


def _grid_quads(p: np.ndarray) -> list[np.ndarray]:
    return [np.array([p[i, j], p[i, j + 1], p[i + 1, j + 1], p[i + 1, j]]) for i in range(p.shape[0] - 1) for j in range(p.shape[1] - 1)]


def obstacle_faces(o: ObstacleGeom) -> list[np.ndarray]:
    """The drawn polygons [m, 3] of an obstacle, world frame."""
    if o.kind == "box":
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
        c = signs * np.asarray(o.size, float)
        quads = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
        local = [c[q] for q in quads]
    else:
        r, h = float(o.size[0]), float(o.size[1]) if o.kind == "capsule" else 0.0
        local = _grid_quads(_sphere_cap(r, h, 0.0, np.pi / 2)) + _grid_quads(_sphere_cap(r, -h, -np.pi / 2, 0.0))
        if h > 0:
            ring = _sphere_cap(r, 0.0, 0.0, 0.0)[0]
            local += _grid_quads(np.stack([ring - [0, 0, h], ring + [0, 0, h]]))
    return [o.pos + p @ o.rot.T for p in local]


def _bounds(m: Motion) -> tuple[np.ndarray, np.ndarray]:
    pts = scene_points(m)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    lo[2] = min(lo[2], 0.0)
    pad = 0.08 * float(np.max(hi - lo)) + 0.05
    return lo - pad, hi + pad


def _draw(ax, m: Motion, f: int, lo, hi, colours, lw: float, obstacles: bool = True) -> None:
    """Frame f of ``m`` into the 3-D axes ``ax`` with the box lo..hi (and the obstacles)."""
    from matplotlib.ticker import MaxNLocator
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    ax.cla()
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(hi - lo))
    ax.view_init(elev=22.0, azim=-45.0)
    for axis, name in ((ax.xaxis, "x"), (ax.yaxis, "y"), (ax.zaxis, "z")):
        axis.set_major_locator(MaxNLocator(3))
        axis.set_label_text(f"{name} (m)", fontsize=7)
    ax.tick_params(labelsize=6, pad=0)
    c = m.chain[f]
    ax.plot(c[:, 0], c[:, 1], c[:, 2], "-", color="0.35", lw=lw, solid_capstyle="round")
    ax.plot(c[1:-2, 0], c[1:-2, 1], c[1:-2, 2], "o", color="tab:orange", ms=lw)
    tray = m.tray_pos[f] + m.tray_corners @ m.tray_rot[f].T
    ax.add_collection3d(Poly3DCollection([tray], facecolor="0.75", edgecolor="0.4", alpha=0.9))
    for i in range(len(m.cup_radius)):
        faces = _cylinder_faces(m.cup_com[f, i], m.cup_rot[f, i], m.cup_radius[i], m.cup_com_height[i])
        ax.add_collection3d(Poly3DCollection(faces, facecolor=colours[i % len(colours)], edgecolor="none", alpha=0.95))
    for o in m.obstacles if obstacles else ():
        poly = Poly3DCollection(obstacle_faces(o), facecolor=OBSTACLE_RGBA, edgecolor=(0.5, 0.28, 0.2, 0.35), linewidth=0.3)
        poly.set_gid(f"obstacle:{o.name}")
        ax.add_collection3d(poly)


def frames(m: Motion, width: int, height: int, title: str = "") -> Iterator[np.ndarray]:
    """Yield the frames [height, width, 3] (uint8) of ``m``: the whole arm and, with cups, a
    close-up that follows the tray."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dpi = 100
    fig = plt.figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    close_up = len(m.cup_radius) > 0
    n = 2 if close_up else 1
    axes = [fig.add_axes((i / n, 0.05, 1.0 / n, 0.86), projection="3d") for i in range(n)]
    lo, hi = _bounds(m)
    half = 0.75 * float(np.max(np.ptp(m.tray_corners, axis=0)))
    centre = m.tray_pos + np.einsum("fij,j->fi", m.tray_rot, m.tray_corners.mean(axis=0))
    colours = CUP_RGBA
    step = float(m.time[1] - m.time[0]) if len(m.time) > 1 else 0.0
    try:
        for f in range(len(m.time)):
            _draw(axes[0], m, f, lo, hi, colours, lw=4)
            if close_up:
                _draw(axes[1], m, f, centre[f] - half, centre[f] + half, colours, lw=8, obstacles=False)
            fig.suptitle(f"{title}   {time_label(m.time[f], step)}".strip(), fontsize=9)
            fig.canvas.draw()
            yield np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    finally:
        plt.close(fig)
