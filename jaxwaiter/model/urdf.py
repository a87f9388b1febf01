"""Write a ``Robot`` as URDF (for tools that read only URDF, such as pytorch-kinematics).

A MuJoCo joint may sit at an anchor point off its body's origin; URDF joints sit at the child
frame's origin. Each joint j therefore becomes a revolute/prismatic joint into a massless
link ``<link>_axis`` placed at the anchor, then a fixed joint back to the link frame."""

from __future__ import annotations

import numpy as np

from .robot import HINGE, Robot


def matrix_to_rpy(rot: np.ndarray) -> np.ndarray:
    """URDF rpy (R = Rz(y) Ry(p) Rx(r)) of a rotation matrix."""
    r = np.arctan2(rot[2, 1], rot[2, 2])
    p = -np.arcsin(np.clip(rot[2, 0], -1.0, 1.0))
    y = np.arctan2(rot[1, 0], rot[0, 0])
    return np.array([r, p, y])


def _origin(pos, rot) -> str:
    xyz = " ".join(f"{v:.17g}" for v in np.asarray(pos))
    rpy = " ".join(f"{v:.17g}" for v in matrix_to_rpy(np.asarray(rot)))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def _lim(v: float, default: float) -> float:
    return float(v) if np.isfinite(v) else default


def robot_to_urdf(robot: Robot, tray_link: str = "tray_frame") -> str:
    """URDF text of ``robot``: links with inertias, joints, the EE link and the tray frame."""
    out = [f'<robot name="{robot.name.replace(":", "_")}">', '  <link name="world"/>']
    lim = robot.limits()
    parent = "world"
    for j in range(robot.n_joints):
        link = robot.link_names[j]
        axis_link = f"{link}_axis"
        a = np.asarray(robot.joint_anchor[j])
        p = np.asarray(robot.link_pos[j]) + np.asarray(robot.link_rot[j]) @ a
        jtype = "revolute" if robot.joint_types[j] == HINGE else "prismatic"
        lo, hi = _lim(lim["q_min"][j], -1e3), _lim(lim["q_max"][j], 1e3)
        m = float(robot.mass[j])
        c = np.asarray(robot.com[j])
        ii = np.asarray(robot.inertia[j])
        out += [
            f'  <link name="{axis_link}"/>',
            f'  <link name="{link}">',
            f"    <inertial><origin xyz=\"{c[0]:.17g} {c[1]:.17g} {c[2]:.17g}\"/><mass value=\"{max(m, 1e-9):.17g}\"/>"
            f'<inertia ixx="{ii[0, 0]:.17g}" iyy="{ii[1, 1]:.17g}" izz="{ii[2, 2]:.17g}" ixy="{ii[0, 1]:.17g}" '
            f'ixz="{ii[0, 2]:.17g}" iyz="{ii[1, 2]:.17g}"/></inertial>',
            "  </link>",
            f'  <joint name="{robot.joint_names[j]}" type="{jtype}">',
            f'    <parent link="{parent}"/><child link="{axis_link}"/>',
            f"    {_origin(p, robot.link_rot[j])}",
            f'    <axis xyz="{" ".join(f"{v:.17g}" for v in robot.joint_axes[j])}"/>',
            f'    <limit lower="{lo:.17g}" upper="{hi:.17g}" effort="{_lim(lim["tau_max"][j], 1e6):.17g}" '
            f'velocity="{_lim(lim["qd_max"][j], 1e6):.17g}"/>',
            f'    <dynamics damping="{float(robot.damping[j]):.17g}" friction="{float(robot.coulomb[j]):.17g}"/>',
            "  </joint>",
            f'  <joint name="{link}_anchor" type="fixed"><parent link="{axis_link}"/><child link="{link}"/>',
            f"    {_origin(-a, np.eye(3))}</joint>",
        ]
        parent = link
    ee = f"{robot.ee_link}_ee" if robot.ee_link in robot.link_names else robot.ee_link
    out += [
        f'  <link name="{ee}"/>',
        f'  <joint name="{ee}_fixed" type="fixed"><parent link="{parent}"/><child link="{ee}"/>',
        f"    {_origin(robot.ee_pos, robot.ee_rot)}</joint>",
        f'  <link name="{tray_link}"/>',
        f'  <joint name="{tray_link}_fixed" type="fixed"><parent link="{ee}"/><child link="{tray_link}"/>',
        f"    {_origin(robot.tray_pos, robot.tray_rot)}</joint>",
        "</robot>",
    ]
    return "\n".join(out) + "\n"
