"""pytorch-kinematics oracle: forward kinematics and geometric Jacobian of a URDF chain.

inputs.npz: urdf (str), ee (str: end link), qs [B, n]; outputs.npz: joint_names [n] (str),
mats [B, 4, 4] (pose of ``ee`` in the base frame), jacs [B, 6, n] (linear rows first), float64.
"""

import os
import sys

import numpy as np
import pytorch_kinematics as pk
import pytorch_kinematics.urdf as pk_urdf
import torch
from pytorch_kinematics import transforms as tf


def _float64_urdf_origins():
    """pytorch-kinematics 0.10 parses URDF rpy in float32 (errors ~1e-8); parse in float64."""

    def convert(origin):
        if origin is None:
            return tf.Transform3d(dtype=torch.float64)
        rpy = torch.tensor(origin.rpy, dtype=torch.float64)
        return tf.Transform3d(rot=tf.quaternion_from_euler(rpy, "sxyz"), pos=torch.tensor(origin.xyz, dtype=torch.float64),
                              dtype=torch.float64)

    pk_urdf._convert_transform = convert
    for fn in (pk.chain.Chain.__init__, pk.frame.Joint.__init__):
        fn.__defaults__ = tuple(torch.float64 if d is torch.float32 else d for d in fn.__defaults__)


def main(tmp: str) -> None:
    with np.load(os.path.join(tmp, "inputs.npz")) as f:
        urdf, ee, qs = str(f["urdf"]), str(f["ee"]), f["qs"]
    _float64_urdf_origins()
    torch.set_default_dtype(torch.float64)
    chain = pk.build_serial_chain_from_urdf(urdf, ee)
    tq = torch.tensor(qs, dtype=torch.float64)
    np.savez(os.path.join(tmp, "outputs.npz"), joint_names=np.asarray(chain.get_joint_parameter_names()),
             mats=chain.forward_kinematics(tq).get_matrix().numpy(), jacs=chain.jacobian(tq).numpy())


if __name__ == "__main__":
    main(sys.argv[1])
