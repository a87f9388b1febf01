"""The ``[tray]`` table of a scenario: tray frames, usable surface, and the tray's rigid body.

Frames (docs/scenario.md, "[tray]"): the tray frame T sits at ``pose`` (xyz, URDF rpy) in the
EE link frame; the tray surface frame E, where the cups stand, is T moved ``surface_height``
along T's z axis (same axes). Cup positions, ``extent`` and goal poses are given in frame E. The
tray's mass, centre of mass (frame T) and inertia (about the centre of mass, T axes; or that of
a solid box of ``size``) are fixed to the EE link and enter the motor torques.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from ..errors import field_error
from ..model.loader import rpy_to_matrix

TRAY_KEYS = {"extent", "pose", "surface_height", "mass", "com", "inertia", "size"}
"""Keys of the ``[tray]`` table."""

UNBOUNDED_EXTENT = (-1e9, 1e9, -1e9, 1e9)
"""Tray extent when none is given: the cups' positions are not bounded."""


class TrayMount(NamedTuple):
    """The parsed ``[tray]`` table, in the EE link frame."""

    surface_pose: np.ndarray
    """[4, 4] pose of the tray surface frame E in the EE link frame (m)."""
    extent: np.ndarray
    """[4] usable surface (x_min, x_max, y_min, y_max) in frame E (m)."""
    mass: float
    """Mass of the tray body (kg); 0: the tray is part of the robot file or massless."""
    com: np.ndarray
    """[3] centre of mass of the tray body in the EE link frame (m)."""
    inertia: np.ndarray
    """[3, 3] inertia of the tray body about its centre of mass, EE link axes (kg m^2)."""


def box_inertia(mass: float, size) -> np.ndarray:
    """[3, 3] inertia of a solid box of edge lengths ``size`` (m) about its centre, box axes."""
    lx, ly, lz = (float(v) for v in size)
    return mass / 12.0 * np.diag([ly**2 + lz**2, lx**2 + lz**2, lx**2 + ly**2])


def _vec(value: Any, field: str, n: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise field_error(field, value, f"{n} numbers") from None
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise field_error(field, value, f"{n} finite numbers")
    return arr


def _number(value: Any, field: str, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise field_error(field, value, what)
    return float(value)


def _pose(value: Any, field: str) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(value, dict) or set(value) - {"xyz", "rpy"}:
        raise field_error(field, value, "a table { xyz = [x, y, z] (m), rpy = [roll, pitch, yaw] (rad) }")
    xyz = _vec(value.get("xyz", [0.0, 0.0, 0.0]), f"{field}.xyz", 3)
    rpy = _vec(value.get("rpy", [0.0, 0.0, 0.0]), f"{field}.rpy", 3)
    return xyz, rpy_to_matrix(rpy)


def parse_tray(tray: Any, legacy_offset: Any = None) -> TrayMount:
    """Validate the ``[tray]`` table; ``legacy_offset`` is ``[robot] tray_offset`` (= ``tray.pose``)."""
    if not isinstance(tray, dict):
        raise field_error("tray", tray, "a table [tray]")
    for key in tray:
        if key not in TRAY_KEYS:
            raise field_error(f"tray.{key}", tray[key], f"an unknown key; valid keys here: {sorted(TRAY_KEYS)}")
    if "pose" in tray and legacy_offset is not None:
        raise field_error("robot.tray_offset", legacy_offset, "absent when tray.pose is given (both place the tray frame)")
    xyz, rot = _pose(tray["pose"], "tray.pose") if "pose" in tray else (
        _pose(legacy_offset, "robot.tray_offset") if legacy_offset is not None else (np.zeros(3), np.eye(3)))

    extent = _vec(tray["extent"], "tray.extent", 4) if "extent" in tray else np.array(UNBOUNDED_EXTENT)
    if extent[0] >= extent[1] or extent[2] >= extent[3]:
        raise field_error("tray.extent", extent.tolist(), "[x_min, x_max, y_min, y_max] with x_min < x_max, y_min < y_max")

    size = None
    if "size" in tray:
        size = _vec(tray["size"], "tray.size", 3)
        if np.any(size <= 0):
            raise field_error("tray.size", size.tolist(), "three positive edge lengths [x, y, z] of the tray box (m)")
    height = _number(tray.get("surface_height", size[2] if size is not None else 0.0), "tray.surface_height",
                     "a height of the tray surface above the tray frame T along its z axis (m)")

    mass = _number(tray.get("mass", 0.0), "tray.mass", "a mass >= 0 (kg)")
    if mass < 0:
        raise field_error("tray.mass", mass, "a mass >= 0 (kg)")
    body_keys = [k for k in ("com", "inertia", "size") if k in tray]
    if mass == 0 and body_keys:
        raise field_error(f"tray.{body_keys[0]}", tray[body_keys[0]], "given together with a tray.mass > 0 (kg)")
    if "inertia" in tray and size is not None:
        raise field_error("tray.inertia", tray["inertia"], "either inertia or size (box inertia), not both")
    com_t = _vec(tray["com"], "tray.com", 3) if "com" in tray else np.array([0.0, 0.0, height - size[2] / 2 if size is not None else 0.0])
    inertia_t = np.zeros((3, 3))
    if mass > 0:
        if size is not None:
            inertia_t = box_inertia(mass, size)
        elif "inertia" in tray:
            try:
                arr = np.asarray(tray["inertia"], dtype=float)
            except (TypeError, ValueError):
                arr = np.zeros(0)
            if arr.shape == (3,):
                arr = np.diag(arr)
            if arr.shape != (3, 3) or not np.all(np.isfinite(arr)):
                raise field_error("tray.inertia", tray["inertia"], "[ixx, iyy, izz] or a 3x3 matrix about the centre of mass (kg m^2)")
            if not np.allclose(arr, arr.T) or np.min(np.linalg.eigvalsh(0.5 * (arr + arr.T))) < 0:
                raise field_error("tray.inertia", tray["inertia"], "a symmetric positive semidefinite matrix (kg m^2)")
            inertia_t = 0.5 * (arr + arr.T)
        else:
            raise field_error("tray.mass", mass, "given with the tray's size = [x, y, z] (box) or inertia (kg m^2)")

    surface = np.eye(4)
    surface[:3, :3] = rot
    surface[:3, 3] = xyz + rot @ np.array([0.0, 0.0, height])
    return TrayMount(surface, extent, mass, xyz + rot @ com_t, rot @ inertia_t @ rot.T)
