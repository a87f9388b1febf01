"""Static obstacles of a scenario (``[[obstacles]]``) and the clearance they demand
(``[clearance]``): spheres and capsules (segments with a radius) and boxes, in the world frame
(the robot's base frame), metres and radians."""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from .._pytree import pytree_dataclass, static_field
from ..errors import field_error

OBSTACLE_SHAPES = ("sphere", "capsule", "box")
"""The shapes an ``[[obstacles]]`` entry may have."""

DEFAULT_MARGIN = 0.02
"""[m] default ``[clearance] margin``: the smallest distance allowed between the robot, tray or
cups and an obstacle."""

DEFAULT_LINK_RADIUS = 0.05
"""[m] default ``[clearance] link_radius``: radius of the capsule fitted around each link."""

_KEYS = {
    "sphere": {"name", "shape", "center", "radius"},
    "capsule": {"name", "shape", "a", "b", "radius"},
    "box": {"name", "shape", "center", "half_size", "cardan"},
}
_CLEARANCE_KEYS = {"margin", "link_radius"}


@pytree_dataclass
class Obstacles:
    """The static obstacles (capsules first, spheres among them with equal end points, then
    boxes) and the clearance settings."""

    cap_a: Any
    """[nc, 3] first end point of each capsule obstacle, world frame (m)."""
    cap_b: Any
    """[nc, 3] second end point of each capsule obstacle (= cap_a for a sphere), world frame (m)."""
    cap_radius: Any
    """[nc] radius of each capsule obstacle (m)."""
    box_center: Any
    """[nb, 3] centre of each box, world frame (m)."""
    box_rot: Any
    """[nb, 3, 3] orientation of each box's axes in the world frame."""
    box_half: Any
    """[nb, 3] half side lengths of each box along its own axes (m)."""
    margin: Any
    """[] smallest distance allowed between a body and an obstacle (m)."""
    link_radius: Any
    """[n] radius of the capsule fitted around each link (m)."""
    cap_names: tuple = static_field(default=())
    """Name of each capsule obstacle."""
    box_names: tuple = static_field(default=())
    """Name of each box."""
    cap_shapes: tuple = static_field(default=())
    """'sphere' or 'capsule' for each capsule obstacle."""

    @property
    def names(self) -> tuple:
        """Obstacle names in row order (capsules, then boxes)."""
        return self.cap_names + self.box_names


def _vec(value: Any, field: str, shape: tuple) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise field_error(field, value, f"numbers of shape {shape}") from None
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise field_error(field, value, f"finite numbers of shape {shape} (m)")
    return arr


def _pos(value: Any, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value <= 0:
        raise field_error(field, value, "a positive number (m)")
    return float(value)


def parse_obstacles(raw: Any, clearance: Any, n_joints: int) -> Obstacles | None:
    """``Obstacles`` from the ``[[obstacles]]`` array and the ``[clearance]`` table (None when
    there are no obstacles); errors name the field, the value and what is valid."""
    from ..dynamics.spatial import cardan_to_matrix

    if not isinstance(clearance, dict):
        raise field_error("clearance", clearance, "a table with margin and link_radius (m)")
    for key in clearance:
        if key not in _CLEARANCE_KEYS:
            raise field_error(f"clearance.{key}", clearance[key], f"an unknown key; valid keys here: {sorted(_CLEARANCE_KEYS)}")
    if not isinstance(raw, list):
        raise field_error("obstacles", raw, "an array of tables [[obstacles]]")
    if not raw:
        if clearance:
            raise field_error("clearance", clearance, "a table only with [[obstacles]] (there are none)")
        return None
    caps, boxes, names = [], [], []
    for i, ob in enumerate(raw):
        where = f"obstacles[{i}]"
        if not isinstance(ob, dict):
            raise field_error(where, ob, "a table")
        shape = ob.get("shape")
        if shape not in OBSTACLE_SHAPES:
            raise field_error(f"{where}.shape", shape, f"one of {OBSTACLE_SHAPES}")
        for key in ob:
            if key not in _KEYS[shape]:
                raise field_error(f"{where}.{key}", ob[key], f"an unknown key of a {shape}; valid keys: {sorted(_KEYS[shape])}")
        for key in sorted(_KEYS[shape] - {"name", "shape", "cardan"}):
            if key not in ob:
                raise field_error(f"{where}.{key}", None, f"a required field of a {shape}")
        name = str(ob.get("name", f"obstacle{i + 1}"))
        if name in names:
            raise field_error(f"{where}.name", name, "a name not used by another obstacle")
        names.append(name)
        if shape == "box":
            cardan = _vec(ob.get("cardan", [0.0, 0.0, 0.0]), f"{where}.cardan", (3,))
            half = _vec(ob["half_size"], f"{where}.half_size", (3,))
            if np.any(half <= 0):
                raise field_error(f"{where}.half_size", ob["half_size"], "three positive half side lengths (m)")
            boxes.append((name, _vec(ob["center"], f"{where}.center", (3,)), np.asarray(cardan_to_matrix(jnp.asarray(cardan))), half))
        else:
            a = _vec(ob["center"] if shape == "sphere" else ob["a"], f"{where}.{'center' if shape == 'sphere' else 'a'}", (3,))
            b = a if shape == "sphere" else _vec(ob["b"], f"{where}.b", (3,))
            caps.append((name, shape, a, b, _pos(ob["radius"], f"{where}.radius")))
    margin = clearance.get("margin", DEFAULT_MARGIN)
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not np.isfinite(margin) or margin < 0:
        raise field_error("clearance.margin", margin, "a number >= 0 (m)")
    lr = clearance.get("link_radius", DEFAULT_LINK_RADIUS)
    lr = np.full(n_joints, _pos(lr, "clearance.link_radius")) if not isinstance(lr, list) else _vec(lr, "clearance.link_radius", (n_joints,))
    if np.any(lr <= 0):
        raise field_error("clearance.link_radius", lr.tolist(), f"{n_joints} positive radii (m), one per link, or one number")
    f = lambda xs, shape: jnp.asarray(np.reshape(np.asarray(xs, dtype=float), shape))  # noqa: E731
    return Obstacles(
        cap_a=f([c[2] for c in caps], (len(caps), 3)), cap_b=f([c[3] for c in caps], (len(caps), 3)),
        cap_radius=f([c[4] for c in caps], (len(caps),)),
        box_center=f([b[1] for b in boxes], (len(boxes), 3)), box_rot=f([b[2] for b in boxes], (len(boxes), 3, 3)),
        box_half=f([b[3] for b in boxes], (len(boxes), 3)),
        margin=jnp.asarray(float(margin)), link_radius=jnp.asarray(lr),
        cap_names=tuple(c[0] for c in caps), box_names=tuple(b[0] for b in boxes), cap_shapes=tuple(c[1] for c in caps),
    )


def obstacles_to_dict(obs: Obstacles) -> dict:
    """The obstacles and clearance as plain JSON-ready data (the TOML tables' form)."""
    out = []
    for i, name in enumerate(obs.cap_names):
        a, b, r = (np.asarray(x[i], dtype=float).tolist() for x in (obs.cap_a, obs.cap_b, obs.cap_radius))
        out.append({"name": name, "shape": "sphere", "center": a, "radius": r} if obs.cap_shapes[i] == "sphere"
                   else {"name": name, "shape": "capsule", "a": a, "b": b, "radius": r})
    for i, name in enumerate(obs.box_names):
        out.append({"name": name, "shape": "box", "center": np.asarray(obs.box_center[i], dtype=float).tolist(),
                    "rotation": np.asarray(obs.box_rot[i], dtype=float).tolist(),
                    "half_size": np.asarray(obs.box_half[i], dtype=float).tolist()})
    return {"obstacles": out, "clearance": {"margin": float(obs.margin),
                                            "link_radius": np.asarray(obs.link_radius, dtype=float).tolist()}}
