"""A small waiter task with a wall between start and goal: a two-joint arm (yaw, then pitch at
the shoulder) carries one cup a quarter turn around its base; a box wall taller than the arm's
shoulder stands across the horizontal path, so the arm must lift the tray over it; the
shoulder (pitch) is slower than the base (yaw), so the detour takes time."""

from __future__ import annotations

import copy

from jaxwaiter.scenario.scenario import scenario_from_dict

LIFTER = """<robot name="lifter">
  <link name="base"/>
  <link name="turret"><inertial><origin xyz="0 0 0.05"/><mass value="2.0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="arm"><inertial><origin xyz="0.3 0 0"/><mass value="1.0"/>
    <inertia ixx="0.002" iyy="0.03" izz="0.03" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="plate"/>
  <joint name="yaw" type="revolute"><parent link="base"/><child link="turret"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1000" velocity="2"/></joint>
  <joint name="pitch" type="revolute"><parent link="turret"/><child link="arm"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 1 0"/><limit lower="-1.2" upper="1.2" effort="1000" velocity="2"/></joint>
  <joint name="plate_fixed" type="fixed"><parent link="arm"/><child link="plate"/><origin xyz="0.6 0 0"/></joint>
</robot>
"""

WALL_YAW = 0.75
"""[rad] direction of the wall's midline from the base (start yaw 0, goal yaw 1.5)."""
WALL_TOP = 0.45
"""[m] height of the wall's top (the shoulder is at 0.4 m)."""


def wall_dict(with_wall: bool = True, N: int = 24, wall_distance: float = 0.55) -> dict:
    """The scenario table (robot file ``lifter.urdf`` next to it); ``wall_distance`` [m]: of the
    wall's middle from the base axis (out of reach beyond 1 m: the same problem structure, the
    clearance rows never active)."""
    import math

    r_mid, half_len, half_thick = wall_distance, 0.25, 0.02
    d = {
        "robot": {"file": "lifter.urdf", "ee_link": "plate", "limits": {"qdd_max": [6.0, 1.5], "qddd_max": [60.0, 15.0]}},
        "tray": {"extent": [-0.08, 0.08, -0.08, 0.08]},
        "cups": [{"name": "cup", "position": [0.0, 0.0], "mass": 0.2, "footprint_radius": 0.03, "mu0": 0.8, "height": 0.08}],
        "start": {"q": [0.0, 0.0]},
        "goal": {"q": [1.5, 0.0]},
        "ocp": {"N": N, "k": 1e-6},
    }
    if with_wall:
        d["obstacles"] = [{
            "name": "wall", "shape": "box",
            "center": [r_mid * math.cos(WALL_YAW), r_mid * math.sin(WALL_YAW), WALL_TOP / 2],
            "half_size": [half_len, half_thick, WALL_TOP / 2], "cardan": [0.0, 0.0, WALL_YAW],
        }]
        d["clearance"] = {"margin": 0.02, "link_radius": 0.03}
    return d


def wall_scenario(tmp_path, with_wall: bool = True, N: int = 24, wall_distance: float = 0.55, **changes):
    """The scenario, its robot file written to ``tmp_path``."""
    (tmp_path / "lifter.urdf").write_text(LIFTER)
    d = copy.deepcopy(wall_dict(with_wall, N, wall_distance))
    d.update(changes)
    return scenario_from_dict(d, base_dir=str(tmp_path))
