"""C MuJoCo as the reference: the same robot file compiled by MuJoCo, cups welded to the tray."""

from __future__ import annotations

import mujoco
import numpy as np

from jaxwaiter.model.loader import model_spec


def robot_model(path: str, ee_link: str, robot=None, cups=None):
    """MjModel of the robot file; with ``cups``, each cup a body welded to the EE link at its
    place on the tray (robot's tray offset). Coulomb friction is removed (MuJoCo treats it as
    a constraint, not a torque; jaxwaiter's smooth Coulomb term is tested on its own)."""
    spec = model_spec(path)
    if cups is not None:
        body = spec.body(ee_link)
        tp, tr = np.asarray(robot.tray_pos), np.asarray(robot.tray_rot)
        for i in range(cups.mass.shape[0]):
            c = body.add_body(name=f"cup_{i}")
            com = np.concatenate([np.asarray(cups.position[i]), [float(cups.com_height[i])]])
            c.pos = tp + tr @ com
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, tr.flatten())
            c.quat = quat
            c.ipos = np.zeros(3)
            c.iquat = np.array([1.0, 0.0, 0.0, 0.0])
            c.mass = float(cups.mass[i])
            c.fullinertia = np.asarray(cups.inertia[i])[[0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]]
            c.explicitinertial = True
    model = spec.compile()
    model.dof_frictionloss[:] = 0.0
    return model


def dof_indices(model, robot):
    """MuJoCo dof index of each of the robot's chain joints."""
    return np.array([model.jnt_dofadr[model.joint(n).id] for n in robot.joint_names])


def qpos_indices(model, robot):
    """MuJoCo qpos index of each of the robot's chain joints."""
    return np.array([model.jnt_qposadr[model.joint(n).id] for n in robot.joint_names])
