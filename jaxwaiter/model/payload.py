"""Rigid bodies fixed to the EE link (a tray, a gripper): lumped into the last link's inertia.

A body fixed to the EE link moves with the last moving link, so its mass properties simply add
to that link's: mass adds, the centres of mass combine by their mass-weighted mean, and the
rotational inertias move to the common centre of mass (parallel-axis theorem) after rotating
into the link's axes. Inverse dynamics (motor torques) then include the body exactly.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._pytree import replace
from .robot import Robot


def mount_on_ee(robot: Robot, mass: float, com, inertia) -> Robot:
    """A copy of ``robot`` with a rigid body fixed to its EE link.

    Args:
      mass: the body's mass (kg, >= 0; 0 returns the robot unchanged).
      com: [3] its centre of mass in the EE link frame (m).
      inertia: [3, 3] its rotational inertia about its centre of mass, EE link axes (kg m^2).
    """
    if mass == 0.0:
        return robot
    ee_p, ee_r = np.asarray(robot.ee_pos, dtype=float), np.asarray(robot.ee_rot, dtype=float)
    c_b = ee_p + ee_r @ np.asarray(com, dtype=float)  # in the last link's frame
    i_b = ee_r @ np.asarray(inertia, dtype=float) @ ee_r.T
    m_l = float(robot.mass[-1])
    c_l = np.asarray(robot.com[-1], dtype=float)
    i_l = np.asarray(robot.inertia[-1], dtype=float)
    m = m_l + float(mass)
    c = (m_l * c_l + float(mass) * c_b) / m

    def shift(m_i: float, d: np.ndarray) -> np.ndarray:
        return m_i * (np.dot(d, d) * np.eye(3) - np.outer(d, d))

    i_new = i_l + shift(m_l, c_l - c) + i_b + shift(float(mass), c_b - c)
    i_new = 0.5 * (i_new + i_new.T)
    return replace(
        robot,
        mass=jnp.asarray(robot.mass).at[-1].set(m),
        com=jnp.asarray(robot.com).at[-1].set(jnp.asarray(c)),
        inertia=jnp.asarray(robot.inertia).at[-1].set(jnp.asarray(i_new)),
    )


def lump_cups(scenario, indices):
    """``scenario`` with the cups ``indices`` fixed to the EE link (each a rigid body at its
    centre of mass on the tray, ``mount_on_ee``) and removed from its cups: the torques carry
    them exactly and they have no contact rows of their own (a problem that models their
    contact otherwise, e.g. on a vibrating tray or with sloshing liquid, adds its own rows)."""
    robot = scenario.robot
    cups = scenario.cups
    rot, pos = np.asarray(robot.tray_rot, dtype=float), np.asarray(robot.tray_pos, dtype=float)
    lumped = sorted({int(i) for i in indices})
    for i in lumped:
        com_tray = np.concatenate([np.asarray(cups.position[i], dtype=float), [float(cups.com_height[i])]])
        robot = mount_on_ee(robot, float(cups.mass[i]), pos + rot @ com_tray, rot @ np.asarray(cups.inertia[i], dtype=float) @ rot.T)
    keep = np.asarray([i for i in range(scenario.n_cups) if i not in lumped], dtype=int)
    return replace(scenario, robot=robot, cups=jax.tree_util.tree_map(lambda a: a[keep], cups),
                   cup_names=tuple(scenario.cup_names[i] for i in keep))
