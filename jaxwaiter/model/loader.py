"""``load_robot``: read an MJCF or URDF file through MuJoCo's compiler into a ``Robot``.

The kinematic chain is the path from the world to ``ee_link``. Every body with a joint on that
path becomes a link of the robot; bodies without joints (and side branches whose joints are
locked at their reference position) are lumped rigidly into the nearest moving ancestor. A
URDF's visual and collision geometry is discarded before compiling: dynamics needs none, so a
URDF whose meshes are missing still loads.

Limits that MJCF has no attribute for are read from ``<custom><numeric>`` entries named
``jaxwaiter_qd_max``, ``jaxwaiter_qdd_max``, ``jaxwaiter_qddd_max``, ``jaxwaiter_tau_max`` (one
value per chain joint, base to tip); a URDF's ``<limit velocity effort>`` is read directly.
Coulomb friction is MuJoCo's ``frictionloss`` (URDF ``<dynamics friction>``), viscous friction
its ``damping``, rotor inertia its ``armature``.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from importlib import resources
from typing import Any, Sequence

import jax.numpy as jnp
import numpy as np

from ..errors import ModelError, field_error
from .robot import HINGE, SLIDE, Robot

BUILTIN_ROBOTS = ("rx160", "ur5e", "panda")
"""Names of the robot files shipped with the package."""

_CUSTOM_LIMITS = {
    "qd_max": "jaxwaiter_qd_max",
    "qdd_max": "jaxwaiter_qdd_max",
    "qddd_max": "jaxwaiter_qddd_max",
    "tau_max": "jaxwaiter_tau_max",
}


def builtin_robot_path(name: str) -> str:
    """Path of a robot file shipped with the package (``'rx160'``)."""
    if name not in BUILTIN_ROBOTS:
        raise field_error("robot", name, f"a built-in robot {BUILTIN_ROBOTS} or a file path", ModelError)
    ext = "xml" if name == "rx160" else "urdf"
    return str(resources.files("jaxwaiter") / "data" / "robots" / f"{name}.{ext}")


def resolve_robot_path(path: str) -> str:
    """A built-in name or an existing file path, as an absolute path."""
    if path in BUILTIN_ROBOTS:
        return builtin_robot_path(path)
    if not os.path.isfile(path):
        raise field_error(
            "robot file", path, f"an existing MJCF (.xml) or URDF (.urdf) file, or one of {BUILTIN_ROBOTS}", ModelError
        )
    return os.path.abspath(path)


def _pose_matrix(xyz: Sequence[float], rpy: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(xyz, dtype=float), rpy_to_matrix(rpy)


def rpy_to_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, y, z): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = quat / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _read_text(path: str) -> str:
    try:
        with open(path, encoding="utf-8") as fh:
            return fh.read()
    except UnicodeDecodeError as exc:
        raise ModelError(f"robot file {path!r} is not a text robot description (MJCF or URDF): {exc}") from exc


def _root_tag(text: str, path: str) -> ET.Element:
    try:
        return ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"robot file {path!r} is not valid XML, so neither MJCF nor URDF: {exc}") from exc


def _prepare_urdf(text: str, root: ET.Element) -> tuple[str, dict[str, dict[str, float]]]:
    """Strip geometry, keep fixed links, and read the per-joint limits MuJoCo drops."""
    urdf_limits: dict[str, dict[str, float]] = {}
    for joint in root.iter("joint"):
        lim = joint.find("limit")
        if lim is not None:
            entry = {}
            if lim.get("velocity") is not None:
                entry["qd_max"] = float(lim.get("velocity"))
            if lim.get("effort") is not None:
                entry["tau_max"] = float(lim.get("effort"))
            urdf_limits[joint.get("name")] = entry
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    for el in root.findall("mujoco"):
        root.remove(el)
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(mj, "compiler", fusestatic="false", discardvisual="true", inertiafromgeom="false")
    return ET.tostring(root, encoding="unicode"), urdf_limits


def model_spec(path: str) -> Any:
    """A ``mujoco.MjSpec`` of the robot file, prepared as ``load_robot`` compiles it (a URDF
    without geometry), for building simulation scenes around the same model."""
    import mujoco

    path = resolve_robot_path(path)
    text = _read_text(path)
    root = _root_tag(text, path)
    if root.tag == "robot":
        xml, _ = _prepare_urdf(text, root)
        spec = mujoco.MjSpec.from_string(xml)
        spec.modelfiledir = os.path.dirname(path)
        return spec
    if root.tag == "mujoco":
        return mujoco.MjSpec.from_file(path)
    raise ModelError(f"robot file {path!r} has root element <{root.tag}>: expected <mujoco> or <robot>")


def compile_model(path: str) -> tuple[Any, dict[str, dict[str, float]], str]:
    """Compile ``path`` with MuJoCo. Returns (MjModel, URDF limits by joint name, 'mjcf'|'urdf')."""
    import mujoco

    path = resolve_robot_path(path)
    text = _read_text(path)
    root = _root_tag(text, path)
    if root.tag == "robot":
        xml, urdf_limits = _prepare_urdf(text, root)
        kind = "urdf"
        cwd = os.getcwd()
        try:
            os.chdir(os.path.dirname(path))
            model = mujoco.MjModel.from_xml_string(xml)
        except Exception as exc:  # mujoco raises ValueError with the compiler's message
            raise ModelError(f"MuJoCo could not compile URDF {path!r}: {exc}") from exc
        finally:
            os.chdir(cwd)
    elif root.tag == "mujoco":
        urdf_limits, kind = {}, "mjcf"
        try:
            model = mujoco.MjModel.from_xml_path(path)
        except Exception as exc:
            raise ModelError(f"MuJoCo could not compile MJCF {path!r}: {exc}") from exc
    else:
        raise ModelError(
            f"robot file {path!r} has root element <{root.tag}>: a robot description is MJCF (<mujoco>) or URDF (<robot>)"
        )
    return model, urdf_limits, kind


def _body_name(model: Any, b: int) -> str:
    import mujoco

    return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"


def _joint_name(model: Any, j: int) -> str:
    import mujoco

    return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"


def _custom_numeric(model: Any, name: str) -> np.ndarray | None:
    import mujoco

    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, name)
    if i < 0:
        return None
    adr, size = model.numeric_adr[i], model.numeric_size[i]
    return np.array(model.numeric_data[adr : adr + size], dtype=float)


def _tray_offset(tray_offset: Any) -> tuple[np.ndarray, np.ndarray]:
    """Parse ``tray_offset``: None, (xyz, rpy), {'xyz':..., 'rpy':...} or a 4x4 matrix."""
    if tray_offset is None:
        return np.zeros(3), np.eye(3)
    if isinstance(tray_offset, dict):
        unknown = set(tray_offset) - {"xyz", "rpy"}
        if unknown:
            raise field_error("tray_offset", tray_offset, "a dict with keys 'xyz' and 'rpy'")
        xyz, rpy = tray_offset.get("xyz", (0, 0, 0)), tray_offset.get("rpy", (0, 0, 0))
    else:
        arr = np.asarray(tray_offset, dtype=float) if not isinstance(tray_offset, tuple) else None
        if arr is not None and arr.shape == (4, 4):
            return arr[:3, 3].copy(), arr[:3, :3].copy()
        if arr is not None and arr.shape == (3,):
            xyz, rpy = arr, (0.0, 0.0, 0.0)
        else:
            try:
                xyz, rpy = tray_offset
            except (TypeError, ValueError):
                raise field_error(
                    "tray_offset", tray_offset, "None, xyz [3], (xyz [3], rpy [3]), {'xyz','rpy'} or a 4x4 matrix"
                ) from None
    xyz, rpy = np.asarray(xyz, dtype=float), np.asarray(rpy, dtype=float)
    if xyz.shape != (3,) or rpy.shape != (3,):
        raise field_error("tray_offset", tray_offset, "xyz and rpy of shape (3,) each")
    return _pose_matrix(xyz, rpy)


def load_robot(
    path: str,
    ee_link: str | None = None,
    tray_offset: Any = None,
    *,
    coulomb_eps: float = 0.01,
    gravity: Sequence[float] = (0.0, 0.0, -9.81),
) -> Robot:
    """Read an MJCF or URDF robot through MuJoCo's compiler.

    Args:
      path: file path (``.xml`` MJCF or ``.urdf``) or a built-in name (``'rx160'``).
      ee_link: body (link) name the tray is mounted on; default: the last body of the chain
        (the file must then be a single chain).
      tray_offset: pose of the tray frame E in the EE link frame: ``(xyz, rpy)``, a dict with
        those keys, a 4x4 homogeneous matrix, or None (identity).
      coulomb_eps: speed (rad/s) that smooths sign(qd) as tanh(qd / coulomb_eps).
      gravity: world gravity vector (m/s^2).
    """
    import mujoco

    model, urdf_limits, kind = compile_model(path)
    names = [_body_name(model, b) for b in range(model.nbody)]
    if ee_link is None:
        leaves = [b for b in range(1, model.nbody) if b not in set(model.body_parentid[1:])]
        if len(leaves) != 1:
            raise field_error(
                "ee_link", None, f"the name of the EE body; {path!r} has several leaves {[names[b] for b in leaves]}", ModelError
            )
        ee_body = leaves[0]
    else:
        if ee_link not in names:
            raise field_error("ee_link", ee_link, f"a body (link) of {path!r}: {names[1:]}", ModelError)
        ee_body = names.index(ee_link)

    # path world -> ee body
    chain_bodies = []
    b = ee_body
    while b != 0:
        chain_bodies.append(b)
        b = int(model.body_parentid[b])
    chain_bodies.reverse()

    joint_bodies: list[int] = []
    joint_ids: list[int] = []
    for b in chain_bodies:
        nj = int(model.body_jntnum[b])
        if nj == 0:
            continue
        if nj > 1:
            raise ModelError(f"body {names[b]!r} has {nj} joints; jaxwaiter supports one joint per body (split it into bodies)")
        j = int(model.body_jntadr[b])
        jt = int(model.jnt_type[j])
        if jt not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
            raise ModelError(
                f"joint {_joint_name(model, j)!r} on the chain to {names[ee_body]!r} is a "
                f"{mujoco.mjtJoint(jt).name}; only hinge (revolute) and slide (prismatic) joints are supported"
            )
        joint_bodies.append(b)
        joint_ids.append(j)
    if not joint_ids:
        raise ModelError(f"no joint on the chain from the world to {names[ee_body]!r}: nothing to move")
    n = len(joint_ids)

    # world poses at the reference configuration
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0
    mujoco.mj_kinematics(model, data)
    xpos = np.array(data.xpos)
    xmat = np.array(data.xmat).reshape(-1, 3, 3)

    def rel(a: int, b: int) -> tuple[np.ndarray, np.ndarray]:
        """Pose of body b in body a's frame (a = -1: world) at qpos0."""
        if a < 0:
            return xpos[b].copy(), xmat[b].copy()
        return xmat[a].T @ (xpos[b] - xpos[a]), xmat[a].T @ xmat[b]

    # owner of each body: nearest ancestor-or-self that carries a chain joint (-1: world)
    jb_index = {b: i for i, b in enumerate(joint_bodies)}
    owner = np.full(model.nbody, -1)
    for b in range(1, model.nbody):
        a = b
        while a != 0 and a not in jb_index:
            a = int(model.body_parentid[a])
        owner[b] = jb_index.get(a, -1)
    # joints off the chain are locked at qpos0; their bodies lump into their owner
    free_off_chain = [
        _joint_name(model, j)
        for j in range(model.njnt)
        if int(model.jnt_type[j]) == mujoco.mjtJoint.mjJNT_FREE
    ]
    if free_off_chain:
        raise ModelError(f"robot file has free joints {free_off_chain}: a robot description must be a fixed-base arm")

    link_pos = np.zeros((n, 3))
    link_rot = np.zeros((n, 3, 3))
    anchor = np.zeros((n, 3))
    axes, types = [], []
    for i, (b, j) in enumerate(zip(joint_bodies, joint_ids)):
        parent_body = joint_bodies[i - 1] if i > 0 else -1
        p, r = rel(parent_body, b)
        axis = np.array(model.jnt_axis[j], dtype=float)
        axis /= np.linalg.norm(axis)
        a = np.array(model.jnt_pos[j], dtype=float)
        ref = float(model.qpos0[model.jnt_qposadr[j]])
        jtype = HINGE if int(model.jnt_type[j]) == mujoco.mjtJoint.mjJNT_HINGE else SLIDE
        # undo the joint's reference value so that q is MuJoCo's qpos
        if ref != 0.0:
            if jtype == HINGE:
                c, s = np.cos(-ref), np.sin(-ref)
                k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
                rj = np.eye(3) + s * k + (1 - c) * k @ k
                p = p + r @ (a - rj @ a)
                r = r @ rj
            else:
                p = p - ref * (r @ axis)
        link_pos[i], link_rot[i], anchor[i] = p, r, a
        axes.append(tuple(float(v) for v in axis))
        types.append(jtype)

    # lumped inertia of each link, about its centre of mass, in its frame
    mass = np.zeros(n)
    first = np.zeros((n, 3))
    inertia_o = np.zeros((n, 3, 3))  # about link origin
    for b in range(1, model.nbody):
        i = owner[b]
        if i < 0 or model.body_mass[b] <= 0:
            continue
        pb, rb = rel(joint_bodies[i], b)
        m = float(model.body_mass[b])
        ri = _quat_to_matrix(np.array(model.body_iquat[b]))
        c = pb + rb @ np.array(model.body_ipos[b])
        ic = (rb @ ri) @ np.diag(model.body_inertia[b]) @ (rb @ ri).T
        mass[i] += m
        first[i] += m * c
        inertia_o[i] += ic + m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
    com = np.where(mass[:, None] > 0, first / np.maximum(mass, 1e-300)[:, None], 0.0)
    inertia = inertia_o - mass[:, None, None] * (
        np.einsum("ni,ni->n", com, com)[:, None, None] * np.eye(3) - np.einsum("ni,nj->nij", com, com)
    )
    inertia = 0.5 * (inertia + np.swapaxes(inertia, 1, 2))

    ee_p, ee_r = rel(joint_bodies[-1], ee_body)
    tray_p, tray_r = _tray_offset(tray_offset)

    # limits
    inf = np.full(n, np.inf)
    q_min, q_max = -inf.copy(), inf.copy()
    tau_max = inf.copy()
    for i, j in enumerate(joint_ids):
        if model.jnt_limited[j]:
            q_min[i], q_max[i] = model.jnt_range[j]
        if model.jnt_actfrclimited[j]:
            tau_max[i] = np.max(np.abs(model.jnt_actfrcrange[j]))
    lim = {"qd_max": inf.copy(), "qdd_max": inf.copy(), "qddd_max": inf.copy(), "tau_max": tau_max}
    jnames = [_joint_name(model, j) for j in joint_ids]
    for i, jn in enumerate(jnames):
        for key, val in urdf_limits.get(jn, {}).items():
            if val > 0:
                lim[key][i] = val
    for key, cname in _CUSTOM_LIMITS.items():
        vals = _custom_numeric(model, cname)
        if vals is not None:
            if vals.shape != (n,):
                raise ModelError(
                    f"custom numeric {cname!r} in {path!r} has {vals.size} values; it needs {n}, one per chain joint {jnames}"
                )
            lim[key] = vals.copy()
    dof = [int(model.jnt_dofadr[j]) for j in joint_ids]
    g = np.asarray(gravity, dtype=float)
    if g.shape != (3,):
        raise field_error("gravity", gravity, "a vector of shape (3,)")

    f = lambda x: jnp.asarray(x, dtype=jnp.float64)  # noqa: E731
    return Robot(
        link_pos=f(link_pos),
        link_rot=f(link_rot),
        joint_anchor=f(anchor),
        mass=f(mass),
        com=f(com),
        inertia=f(inertia),
        ee_pos=f(ee_p),
        ee_rot=f(ee_r),
        tray_pos=f(tray_p),
        tray_rot=f(tray_r),
        q_min=f(q_min),
        q_max=f(q_max),
        qd_max=f(lim["qd_max"]),
        qdd_max=f(lim["qdd_max"]),
        qddd_max=f(lim["qddd_max"]),
        tau_max=f(lim["tau_max"]),
        damping=f(model.dof_damping[dof]),
        coulomb=f(model.dof_frictionloss[dof]),
        armature=f(model.dof_armature[dof]),
        coulomb_eps=f(coulomb_eps),
        gravity=f(g),
        joint_names=tuple(jnames),
        link_names=tuple(names[b] for b in joint_bodies),
        joint_types=tuple(types),
        joint_axes=tuple(axes),
        parents=tuple(range(-1, n - 1)),
        ee_link=names[ee_body],
        name=kind + ":" + os.path.splitext(os.path.basename(resolve_robot_path(path)))[0],
        source=resolve_robot_path(path),
    )
