"""Recursive Newton-Euler in joint frames, written on components: the OCP's hot path.

The array routines of ``kinematics.py`` and ``inverse_dynamics.py`` (world-frame spatial
algebra on [3], [3, 3] and [6, 6] arrays) are the readable reference. The solver evaluates the
torques and cup wrenches at every node and differentiates them twice; under ``vmap`` those
small arrays become [batch, 3, 3] blocks whose element reads turn into slices, and in reverse
mode into pads of whole arrays (226 pads in one gradient). Here every 3-vector is a tuple of
three scalars and every rotation a tuple of three row tuples, so under ``vmap`` each component
is one contiguous [batch] array, XLA fuses the pass into a few elementwise loops, and the
transposes are elementwise too. The joint axes are static, so zeros and ones in them are
dropped while tracing (``_mul``, ``_add``): a z-axis joint costs a z-axis joint's work.

Frames. Quantities of link i are expressed in its link axes and taken about its *joint
origin* o_i: the anchor point for a hinge (it stays on the axis, so it does not move in the
parent), the link frame origin for a slide. Base: omega = alpha = 0, acceleration of the origin
``base_acc`` (-g for gravity). For joint i with parent p, R = link_rot_i Joint(q_i) and r the
position of o_i in p's joint frame (p's link axes, about o_p):

    omega_i = R^T omega_p + z qd                         (hinge)
    alpha_i = R^T alpha_p + z qdd + (R^T omega_p) x z qd (hinge)
    a_i     = R^T (a_p + alpha_p x r + omega_p x (omega_p x r))  (+ z qdd + 2 omega_i x z qd, slide)

then per body F = m (a_i + alpha x c + omega x (omega x c)), N = I alpha + omega x I omega at the
centre of mass c, and the backward pass f_i = F_i + sum R_ch f_ch, n_i = N_i + c x F_i + sum
(R_ch n_ch + r_ch x R_ch f_ch), tau_i = z . n_i (hinge) or z . f_i (slide).

Equal to ``inverse_dynamics_with_objects`` and ``contact_wrenches_tray`` (tests/test_newton_euler.py).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..model.cup import Cup
from ..model.robot import HINGE, Robot

# ---- scalar algebra that drops literal zeros and ones at trace time ------------------------


def _is(x, c) -> bool:
    return isinstance(x, (int, float)) and x == c


def _mul(a, b):
    if _is(a, 0.0) or _is(b, 0.0):
        return 0.0
    if _is(a, 1.0):
        return b
    if _is(b, 1.0):
        return a
    if _is(a, -1.0):
        return _neg(b)
    if _is(b, -1.0):
        return _neg(a)
    return a * b


def _neg(a):
    return 0.0 if _is(a, 0.0) else -a


def _add(*xs):
    terms = [x for x in xs if not _is(x, 0.0)]
    if not terms:
        return 0.0
    out = terms[0]
    for t in terms[1:]:
        out = out + t
    return out


def _sub(a, b):
    return _add(a, _neg(b))


def vadd(*vs):
    return tuple(_add(*(v[i] for v in vs)) for i in range(3))


def vsub(a, b):
    return tuple(_sub(a[i], b[i]) for i in range(3))


def vscale(a, s):
    return tuple(_mul(a[i], s) for i in range(3))


def cross(a, b):
    return (
        _sub(_mul(a[1], b[2]), _mul(a[2], b[1])),
        _sub(_mul(a[2], b[0]), _mul(a[0], b[2])),
        _sub(_mul(a[0], b[1]), _mul(a[1], b[0])),
    )


def dot(a, b):
    return _add(*(_mul(a[i], b[i]) for i in range(3)))


def mv(m, v):
    """m @ v."""
    return tuple(dot(m[i], v) for i in range(3))


def mtv(m, v):
    """m^T @ v."""
    return tuple(_add(*(_mul(m[j][i], v[j]) for j in range(3))) for i in range(3))


def mm(a, b):
    """a @ b."""
    return tuple(tuple(_add(*(_mul(a[i][j], b[j][c]) for j in range(3))) for c in range(3)) for i in range(3))


def vec(x):
    """[3] array -> tuple of scalars."""
    return (x[0], x[1], x[2])


def mat(x):
    """[3, 3] array -> tuple of row tuples."""
    return tuple((x[i, 0], x[i, 1], x[i, 2]) for i in range(3))


def _static(x):
    """Static numbers (numpy or tuples) -> nested tuples of Python floats."""
    import numpy as np

    return tuple(map(float, x)) if np.ndim(x) == 1 else tuple(tuple(map(float, r)) for r in x)


def _joint_rotation(axis, qi):
    """Rotation about the static unit ``axis`` by qi (Rodrigues), zeros of the axis dropped."""
    k = ((0.0, -axis[2], axis[1]), (axis[2], 0.0, -axis[0]), (-axis[1], axis[0], 0.0))
    k2 = mm(k, k)
    s, omc = jnp.sin(qi), 1.0 - jnp.cos(qi)
    return tuple(
        tuple(_add(1.0 if i == j else 0.0, _mul(k[i][j], s), _mul(k2[i][j], omc)) for j in range(3)) for i in range(3)
    )


def _forward(robot: Robot, q, qd, qdd, acc0):
    """The forward pass in components: (joint origins o_i in their link frames, rotations R_i,
    offsets r_i, and omega_i, alpha_i, a_i of every link, link axes about o_i; module doc)."""
    n = robot.n_joints
    zero3 = (0.0, 0.0, 0.0)
    origin = []  # joint origin of each link in its own link frame
    for i in range(n):
        origin.append(vec(robot.joint_anchor[i]) if robot.joint_types[i] == HINGE else zero3)
    rots, rs, om, al, ac = [], [], [], [], []
    for i in range(n):
        par = robot.parents[i]
        z = _static(robot.joint_axes[i])
        lr = mat(robot.link_rot[i])
        o_par = origin[par] if par >= 0 else zero3
        w_p, a_p, acc_p = (zero3, zero3, vec(acc0)) if par < 0 else (om[par], al[par], ac[par])
        if robot.joint_types[i] == HINGE:
            rot = mm(lr, _joint_rotation(z, q[i]))
            r = vsub(vadd(vec(robot.link_pos[i]), mv(lr, origin[i])), o_par)
        else:
            rot = lr
            r = vsub(vadd(vec(robot.link_pos[i]), mv(lr, vscale(z, q[i]))), o_par)
        acc_o = mtv(rot, vadd(acc_p, cross(a_p, r), cross(w_p, cross(w_p, r))))
        w_in = mtv(rot, w_p)
        zqd = vscale(z, qd[i])
        if robot.joint_types[i] == HINGE:
            w = vadd(w_in, zqd)
            a = vadd(mtv(rot, a_p), vscale(z, qdd[i]), cross(w_in, zqd))
        else:
            w, a = w_in, mtv(rot, a_p)
            acc_o = vadd(acc_o, vscale(z, qdd[i]), vscale(cross(w, zqd), 2.0))
        rots.append(rot)
        rs.append(r)
        om.append(w)
        al.append(a)
        ac.append(acc_o)
    return origin, rots, rs, om, al, ac


def tray_point_specific_force(robot: Robot, q, qd, qdd, r_E):
    """[3] the specific force s = R_E^T (a_P - g) at the point r_E [3] fixed in tray frame E, in
    tray axes (the force per unit mass the tray exerts on a point mass there), from the
    forward pass alone; equal to ``liquid.trajectory.specific_force`` (tests/test_newton_euler.py)."""
    n = robot.n_joints
    origin, _, _, om, al, ac = _forward(robot, q, qd, qdd, -robot.gravity)
    last = n - 1
    rt = mat(robot.ee_rot @ robot.tray_rot)  # tray axes in the last link
    pt = vsub(vec(robot.ee_pos + robot.ee_rot @ robot.tray_pos), origin[last])
    r = vadd(pt, mv(rt, (r_E[0], r_E[1], r_E[2])))
    w, a = om[last], al[last]
    acc = vadd(ac[last], cross(a, r), cross(w, cross(w, r)))
    return jnp.stack([jnp.asarray(x, dtype=jnp.result_type(q)) for x in mtv(rt, acc)])


def rnea_with_cups(robot: Robot, cups: Cup | None, q, qd, qdd, base_acc=None):
    """Motor torques [n] of the rigid bodies with the cups moving rigidly with the tray (no
    friction or armature) and the cup wrenches [k, 6] (f_x, f_y, f_z, M_x, M_y, M_z): force and
    moment the tray exerts on each cup at its footprint centre P, tray frame E.

    ``base_acc`` [3]: acceleration of the base (default -gravity, so accelerations are a - g).
    Use under ``vmap`` for many states; q, qd, qdd are [n]."""
    n = robot.n_joints
    acc0 = -robot.gravity if base_acc is None else base_acc
    origin, rots, rs, om, al, ac = _forward(robot, q, qd, qdd, acc0)

    def body(i, mass, com, inertia):
        """(F, N about the centre of mass) of a body of link i, centre of mass ``com`` about o_i."""
        w, a = om[i], al[i]
        acc_c = vadd(ac[i], cross(a, com), cross(w, cross(w, com)))
        force = vscale(acc_c, mass)
        moment = vadd(mv(inertia, a), cross(w, mv(inertia, w)))
        return force, moment

    f, m = [], []
    for i in range(n):
        c = vsub(vec(robot.com[i]), origin[i])
        force, moment = body(i, robot.mass[i], c, mat(robot.inertia[i]))
        f.append(force)
        m.append(vadd(moment, cross(c, force)))

    wrenches = []
    k = 0 if cups is None else cups.mass.shape[0]
    if k:
        last = n - 1
        rt_np = robot.ee_rot @ robot.tray_rot  # tray axes in the last link (traced constants)
        pt = robot.ee_pos + robot.ee_rot @ robot.tray_pos
        rt = mat(rt_np)
        pt = vsub(vec(pt), origin[last])
        for j in range(k):
            foot = vadd(pt, mv(rt, (cups.position[j, 0], cups.position[j, 1], 0.0)))
            d = mv(rt, (0.0, 0.0, cups.com_height[j]))  # c - P
            i_w = mat(rt_np @ cups.inertia[j] @ rt_np.T)
            force, moment = body(last, cups.mass[j], vadd(foot, d), i_w)
            m_p = vadd(moment, cross(d, force))
            f[last] = vadd(f[last], force)
            m[last] = vadd(m[last], moment, cross(vadd(foot, d), force))
            wrenches.append(jnp.stack([jnp.asarray(x) for x in mtv(rt, force) + mtv(rt, m_p)]))

    tau = [None] * n
    for i in reversed(range(n)):
        z = _static(robot.joint_axes[i])
        tau[i] = dot(z, m[i]) if robot.joint_types[i] == HINGE else dot(z, f[i])
        par = robot.parents[i]
        if par >= 0:
            fr = mv(rots[i], f[i])
            f[par] = vadd(f[par], fr)
            m[par] = vadd(m[par], mv(rots[i], m[i]), cross(rs[i], fr))
    tau = jnp.stack([jnp.asarray(t, dtype=jnp.result_type(q)) for t in tau])
    wrench = jnp.stack(wrenches) if k else jnp.zeros((0, 6), dtype=tau.dtype)
    return tau, wrench


DIFFERENCE_STEP = 1e-7
"""Relative step of ``weighted_hessian``'s central differences: h_i = this (1 + |p_i|)."""


def weighted_hessian(y_fun, p, ybar, n: int):
    """[3n, 3n] the Hessian of ybar^T Y(p) in p = (q, qd, qdd) for outputs Y of the inverse
    dynamics (torques, cup wrenches: affine in qdd, so the (qdd, qdd) block is zero), by central
    differences of the exact gradient along q and qd: column j is (g(p + h_j e_j) - g(p - h_j
    e_j)) / (2 h_j) with g = grad(ybar^T Y), 4n gradients (reverse mode) at once. Against the
    autodiff Hessian on 76 random states of the paper robot: median 1.4e-9, worst 5e-8 of each
    state's largest entry, at a fifth of its compile time and less run time than
    forward-over-reverse tangents (docs/benchmarks.md; tests/test_newton_euler.py checks 1e-8). Exact alternatives measured and not used:
    fourth-order differences and the complex step, each about 15 ms more per solver iteration."""
    gfun = jax.grad(lambda pp: jnp.dot(ybar, y_fun(pp)))
    m = 2 * n
    h = DIFFERENCE_STEP * (1.0 + jnp.abs(p[:m]))
    h = (p[:m] + h) - p[:m]  # a step the floating-point numbers represent exactly
    e = jnp.eye(3 * n, dtype=p.dtype)[:m] * h[:, None]
    g = jax.vmap(gfun)(jnp.concatenate([p[None, :] + e, p[None, :] - e]))  # [2m, 3n]
    cols = (g[:m] - g[m:]) / (2.0 * h[:, None])  # [m, 3n]: d g / d p_j for j < 2n
    hqq = cols[:, :m]
    hqq = 0.5 * (hqq + hqq.T)
    return (jnp.zeros((3 * n, 3 * n), p.dtype).at[:m, :m].set(hqq).at[m:, :m].set(cols[:, m:].T)
            .at[:m, m:].set(cols[:, m:]))


__all__ = ["DIFFERENCE_STEP", "rnea_with_cups", "tray_point_specific_force", "weighted_hessian"]
