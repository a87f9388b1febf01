"""The reference solver: jaxwaiter's optimal control problem written in CasADi and solved by Ipopt.

Formulation (as ``jaxwaiter/problem.py``): time normalised to [0, 1], N intervals; node state
y = (q, q', q'') = (q, t_e qd, t_e^2 qdd), control v = q''' = t_e^3 u, piecewise constant; the
final time t_e is a decision variable. The triple integrator y_{k+1} = A y_k + B v_k is linear
and exact (multiple shooting with linear defects); the objective is
t_e + (k / N) sum |v_k|^2 / t_e^5 (= t_e + k sum h u^T u). Constraints: joint positions as
variable bounds, start and goal at rest as fixed variables, speed, acceleration and motor
torque as two-sided rows |x / x_max| <= 1 at every node, jerk |u / u_max| <= 1 on every
interval, and the four cup conditions as jaxwaiter's rows (``jaxwaiter.dynamics.contact``: slip
and tip as smooth squares, the twist's |M_z| with the same smoothing eps, same slip-twist
coupling). Rows of infinite limits are left out.

The Newton-Euler pass (motor torques with armature, viscous and tanh Coulomb friction, and the
cup wrenches in the tray frame, from the arrays of ``Robot``) is one SX Function of one node,
mapped over the N + 1 nodes; the NLP is expanded to SX (exact Hessian of the Lagrangian) and
solved by Ipopt with MUMPS. Variables are scaled to order one by the limits at the initial
final time. Used by ``bench_solve.py``.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import casadi as ca
import numpy as np

G_REF = 9.81


def _rodrigues(axis, angle):
    """SX rotation about the constant unit ``axis`` by ``angle``."""
    k = ca.DM(np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]]))
    return ca.DM.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * (k @ k)


def _cross(a, b):
    """a x b of two SX or DM 3-vectors."""
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def node_function(scen) -> ca.Function:
    """SX Function (q, qd, qdd) -> (tau [n], wrench [6k]): motor torques (rigid bodies with the
    cups attached, armature, viscous and tanh Coulomb friction) and the wrench the tray exerts
    on each cup at its footprint centre, in the tray frame.

    Recursive Newton-Euler in each link's own axes, about its joint origin (the hinge's anchor,
    or the link frame origin of a slide), base acceleration -gravity; the constant parts (link
    poses, inertias, joint axes) are numbers, so CasADi drops their zeros and ones."""
    r = scen.robot
    n = r.n_joints
    q, qd, qdd = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
    A = lambda x: np.asarray(x, dtype=float)  # noqa: E731
    hinge = [t == "hinge" for t in r.joint_types]
    origin = [A(r.joint_anchor[i]) if hinge[i] else np.zeros(3) for i in range(n)]
    parents = list(r.parents)
    rot, pos, om, al, ac = [], [], [], [], []
    for i in range(n):
        p = parents[i]
        z = A(r.joint_axes[i])
        lr = A(r.link_rot[i])
        o_p = origin[p] if p >= 0 else np.zeros(3)
        if p < 0:
            w_p, a_p, acc_p = ca.DM.zeros(3), ca.DM.zeros(3), ca.DM(-A(r.gravity))
        else:
            w_p, a_p, acc_p = om[p], al[p], ac[p]
        if hinge[i]:
            R = ca.DM(lr) @ _rodrigues(z, q[i])
            rr = ca.DM(A(r.link_pos[i]) + lr @ origin[i] - o_p)
        else:
            R = ca.DM(lr)
            rr = ca.DM(A(r.link_pos[i]) - o_p) + ca.DM(lr @ z) * q[i]
        acc = R.T @ (acc_p + _cross(a_p, rr) + _cross(w_p, _cross(w_p, rr)))
        w_in = R.T @ w_p
        zqd = ca.DM(z) * qd[i]
        if hinge[i]:
            w = w_in + zqd
            a = R.T @ a_p + ca.DM(z) * qdd[i] + _cross(w_in, zqd)
        else:
            w, a = w_in, R.T @ a_p
            acc = acc + ca.DM(z) * qdd[i] + 2 * _cross(w, zqd)
        rot.append(R)
        pos.append(rr)
        om.append(w)
        al.append(a)
        ac.append(acc)

    def body(i, mass, c, inertia):
        """Force and moment about the joint origin of link i of a body at c with inertia at c."""
        w, a = om[i], al[i]
        force = mass * (ac[i] + _cross(a, c) + _cross(w, _cross(w, c)))
        iw = ca.DM(inertia) @ w
        moment = ca.DM(inertia) @ a + _cross(w, iw) + _cross(c, force)
        return force, moment

    fs, ms = [], []
    for i in range(n):
        f, m = body(i, float(r.mass[i]), ca.DM(A(r.com[i]) - origin[i]), A(r.inertia[i]))
        fs.append(f)
        ms.append(m)
    cups, wrenches = scen.cups, []
    last = n - 1
    rt = A(r.ee_rot) @ A(r.tray_rot)  # tray axes in the last link
    pt = A(r.ee_pos) + A(r.ee_rot) @ A(r.tray_pos) - origin[last]
    for j in range(scen.n_cups):
        foot = pt + rt @ np.array([float(cups.position[j, 0]), float(cups.position[j, 1]), 0.0])
        d = rt @ np.array([0.0, 0.0, float(cups.com_height[j])])  # centre of mass - footprint centre
        f, m = body(last, float(cups.mass[j]), ca.DM(foot + d), rt @ A(cups.inertia[j]) @ rt.T)
        fs[last] = fs[last] + f
        ms[last] = ms[last] + m
        m_foot = m - _cross(ca.DM(foot), f)  # moment about the footprint centre
        wrenches.append(ca.vertcat(ca.DM(rt.T) @ f, ca.DM(rt.T) @ m_foot))
    tau = [None] * n
    for i in reversed(range(n)):
        z = ca.DM(A(r.joint_axes[i]))
        tau[i] = ca.dot(z, ms[i]) if hinge[i] else ca.dot(z, fs[i])
        p = parents[i]
        if p >= 0:
            fr = rot[i] @ fs[i]
            fs[p] = fs[p] + fr
            ms[p] = ms[p] + rot[i] @ ms[i] + _cross(pos[i], fr)
    tau = ca.vertcat(*tau) + ca.DM(A(r.armature)) * qdd + ca.DM(A(r.damping)) * qd
    tau = tau + ca.DM(A(r.coulomb)) * ca.tanh(qd / float(r.coulomb_eps))
    wr = ca.vertcat(*wrenches) if wrenches else ca.DM.zeros(0)
    return ca.Function("node", [q, qd, qdd], [tau, wr], ["q", "qd", "qdd"], ["tau", "wrench"])


SMOOTHING_EPS = 1e-6
"""eps of the smoothed norms of the cup conditions (as ``contact_margins``), relative to m G_REF."""
TWIST_FACTOR = 2.0 / 3.0
"""Torsional friction of a uniformly loaded disc: |M_z| <= (2/3) mu0 r0 f_z."""


def _finite(x) -> np.ndarray:
    """Boolean mask of the finite entries of a limit array."""
    return np.isfinite(np.asarray(x, dtype=float))


CUP_ROWS = ("squares", "norms")
"""How the slip and tip rows are written: 'squares' (jaxwaiter's rows, smooth at rest) or 'norms'
((|f_t| -+ turn - mu f_z) / (m g), (|M_t| - r0 f_z) / (m g r0), with the smoothing eps): the same
feasible set; Ipopt's iteration count depends on the form, so the benchmark tries both."""


def stage_function(scen, cup_rows: str = "squares") -> ca.Function:
    """SX Function (y [3n], t_e) -> (g_rates, g_tau, g_cups) of one node: the finite speed and
    acceleration ratios x / x_max, the finite torque ratios tau / tau_max (each bounded by
    [-1, 1]) and the normalised cup conditions per cup (lift, slip with the twist counter-clockwise
    and clockwise, tip, twist; <= 0), slip and tip written as ``cup_rows`` (``CUP_ROWS``)."""
    if cup_rows not in CUP_ROWS:
        raise ValueError(f"cup_rows={cup_rows!r}: expected one of {CUP_ROWS}")
    r = scen.robot
    n = r.n_joints
    y, te = ca.SX.sym("y", 3 * n), ca.SX.sym("t_e")
    q, qd, qdd = y[:n], y[n : 2 * n] / te, y[2 * n :] / (te * te)
    tau, wr = node_function(scen)(q, qd, qdd)

    def ratios(x, lim):
        lim = np.asarray(lim, dtype=float)
        return [x[j] / lim[j] for j in np.flatnonzero(_finite(lim))]

    rates = ratios(qd, r.qd_max) + ratios(qdd, r.qdd_max)
    cups = scen.cups
    coupling = float(scen.slip_twist_coupling)
    margins = []
    for c in range(scen.n_cups):
        m, r0, mu = float(cups.mass[c]), float(cups.footprint_radius[c]), float(cups.mu0[c])
        fs, ms = m * G_REF, m * G_REF * r0
        w = wr[6 * c : 6 * c + 6]
        e_m = SMOOTHING_EPS * ms
        m_z = ca.sqrt(w[5] ** 2 + e_m**2)
        turn = coupling * w[5] / (TWIST_FACTOR * r0)  # the coupled slip row, one per sense of M_z
        if cup_rows == "squares":
            # slip and tip as smooth squares (no kink of |f_t|, |M_t| at rest): the friction
            # budget mu f_z -+ turn and the tipping reach r0 f_z squared
            f_t2 = w[0] ** 2 + w[1] ** 2
            slip_tip = [(f_t2 - (mu * w[2] - turn) ** 2) / (2.0 * mu * fs * fs),
                        (f_t2 - (mu * w[2] + turn) ** 2) / (2.0 * mu * fs * fs),
                        (w[3] ** 2 + w[4] ** 2 - (r0 * w[2]) ** 2) / (2.0 * ms * ms)]
        else:
            f_t = ca.sqrt(w[0] ** 2 + w[1] ** 2 + (SMOOTHING_EPS * fs) ** 2)
            m_t = ca.sqrt(w[3] ** 2 + w[4] ** 2 + e_m**2)
            slip_tip = [(f_t + turn - mu * w[2]) / fs, (f_t - turn - mu * w[2]) / fs, (m_t - r0 * w[2]) / ms]
        margins += [-w[2] / fs, *slip_tip, (m_z - TWIST_FACTOR * mu * r0 * w[2]) / ms]
    outs = [ca.vertcat(*rates), ca.vertcat(*ratios(tau, r.tau_max)), ca.vertcat(*margins)]
    return ca.Function("stage", [y, te], outs, ["y", "t_e"], ["g_rates", "g_tau", "g_cups"])


def integrator_matrices(n: int, N: int):
    """(A [3n, 3n], B [3n, n]): exact step 1/N of the normalised triple integrator."""
    d = 1.0 / N
    eye, z = np.eye(n), np.zeros((n, n))
    a = np.block([[eye, d * eye, d * d / 2 * eye], [z, eye, d * eye], [z, z, eye]])
    b = np.vstack([d**3 / 6 * eye, d * d / 2 * eye, d * eye])
    return a, b


class IpoptModel(NamedTuple):
    """A built NLP: the Ipopt solver, its bounds and the layout of the decision vector."""

    solver: ca.Function
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    scale: np.ndarray
    """[nx] physical variable = scale * decision variable."""
    n: int
    N: int
    build_s: float
    """Seconds to build the NLP and the solver (expansion, derivatives, code generation)."""


def _layout(n: int, N: int):
    """Index helpers of the decision vector [s_0, v_0, s_1, v_1, ..., s_{N-1}, v_{N-1}, s_N],
    s_k = (y_k, t_e,k): as in jaxwaiter, every node carries its own copy of t_e (equal by a
    constraint), so every Jacobian and Hessian block is local to a node and the KKT matrix is
    banded (one t_e shared by all nodes would be a dense row and column)."""
    blk = 4 * n + 1
    k = np.arange(N + 1)[:, None] * blk
    iy = k + np.arange(3 * n)[None, :]  # [N+1, 3n]
    ite = k[:, 0] + 3 * n  # [N+1]
    iv = k[:-1] + 3 * n + 1 + np.arange(n)[None, :]  # [N, n]
    return iy, iv, ite, N * blk + 3 * n + 1


def build(scen, t_ref: float, tol: float = 1e-8, mu_strategy: str = "adaptive", limit_form: str = "product",
          scaled: bool = True, map_mode: str = "serial", expand: bool = True, jit: bool = False, print_level: int = 0,
          max_iter: int = 3000, ipopt_options: dict | None = None, cup_rows: str = "squares") -> IpoptModel:
    """The NLP of ``scen`` and its Ipopt solver. ``t_ref`` [s]: final time that sets the variable
    scaling (the initial guess's). ``limit_form``: speed, acceleration and jerk limits as
    ratios |x^(p) / t_e^p / x_max| <= 1 ('ratio', as jaxwaiter) or multiplied through by
    t_e^p > 0 ('product', the default: linear in speed; same feasible set, fewer iterations);
    ``scaled``: scale the variables to order one by the limits at ``t_ref`` (else unscaled);
    ``map_mode``: how the node function is mapped ('serial', 'thread', 'openmp'); ``expand``:
    one SX graph of all nodes (True) or an MX graph calling the mapped node function and its
    derivatives (False); ``jit``: compile the NLP's functions with the system C compiler (for
    ``expand=False``: the expanded graph is too large to compile); ``ipopt_options``: further
    Ipopt options; ``cup_rows``: the form of the slip and tip rows (``CUP_ROWS``)."""
    if limit_form not in ("ratio", "product"):
        raise ValueError(f"limit_form={limit_form!r}: expected 'ratio' or 'product'")
    t0 = time.perf_counter()
    r = scen.robot
    n, N = r.n_joints, int(scen.N)
    iy, iv, ite, nx = _layout(n, N)
    qd_s = np.where(_finite(r.qd_max), np.asarray(r.qd_max, dtype=float), 10.0) * t_ref
    qdd_s = np.where(_finite(r.qdd_max), np.asarray(r.qdd_max, dtype=float), 100.0) * t_ref**2
    v_s = np.where(_finite(r.qddd_max), np.asarray(r.qddd_max, dtype=float), 1e3) * t_ref**3
    dy = np.concatenate([np.ones(n), qd_s, qdd_s, [t_ref]])  # scale of a node state s
    if not scaled:
        dy, v_s = np.ones_like(dy), np.ones_like(v_s)
    scale = np.ones(nx)
    scale[iy] = dy[None, : 3 * n]
    scale[ite] = dy[3 * n]
    scale[iv] = v_s[None, :]
    z = (ca.SX if expand else ca.MX).sym("z", nx)
    x = z * ca.DM(scale)
    blk = 4 * n + 1
    blocks = ca.reshape(x[: N * blk], blk, N)
    S = ca.horzcat(blocks[: 3 * n + 1, :], x[N * blk :])  # [3n+1, N+1] node states
    Y, TE = S[: 3 * n, :], S[3 * n, :]
    V = blocks[3 * n + 1 :, :]  # [n, N]
    a, b = integrator_matrices(n, N)
    a = np.pad(a, ((0, 1), (0, 1)))
    a[-1, -1] = 1.0  # t_e constant
    b = np.vstack([b, np.zeros((1, n))])
    defects = (S[:, 1:] - (ca.DM(a) @ S[:, :-1] + ca.DM(b) @ V)) / ca.repmat(ca.DM(dy), 1, N)
    stage = stage_function(scen, cup_rows).map(N + 1, map_mode)
    g_rate, g_tau, g_cup = stage(Y, TE)
    two_sided = [ca.vec(g_tau)]
    if limit_form == "ratio":
        two_sided.append(ca.vec(g_rate))
    one_sided = [ca.vec(g_cup)]
    # speed, acceleration (nodes) and jerk (intervals): x^(p) / t_e^p / x_max in [-1, 1], or
    # multiplied through by t_e^p > 0: +-x^(p) / x_max - t_e^p <= 0
    groups = [(Y[n : 2 * n, :], TE, r.qd_max, 1), (Y[2 * n :, :], TE, r.qdd_max, 2), (V, TE[:, :-1], r.qddd_max, 3)]
    for rows, te, lim, p in groups if limit_form == "product" else groups[2:]:
        lim = np.asarray(lim, dtype=float)
        jj = np.flatnonzero(_finite(lim))
        ratio = rows[jj, :] / ca.repmat(ca.DM(lim[jj]), 1, rows.shape[1])
        tp = ca.repmat(te**p, len(jj), 1)
        if limit_form == "ratio":
            two_sided.append(ca.vec(ratio / tp))
        else:
            one_sided += [ca.vec(ratio - tp), ca.vec(-ratio - tp)]
    two, one = ca.vertcat(*two_sided), ca.vertcat(*one_sided)
    g = ca.vertcat(ca.vec(defects), two, one)
    nd, nt, no = defects.numel(), two.numel(), one.numel()
    lbg = np.concatenate([np.zeros(nd), -np.ones(nt), np.full(no, -np.inf)])
    ubg = np.concatenate([np.zeros(nd), np.ones(nt), np.zeros(no)])
    f = TE[0] + float(scen.k) / N * ca.sum2(ca.sum1(V * V) / TE[:, :-1] ** 5)
    # bounds on the physical variables, then divided by the scale
    lbx, ubx = np.full(nx, -np.inf), np.full(nx, np.inf)
    qmin, qmax = np.asarray(r.q_min, dtype=float), np.asarray(r.q_max, dtype=float)
    lbx[iy[:, :n]] = np.where(_finite(qmin), qmin, -np.inf)[None, :]
    ubx[iy[:, :n]] = np.where(_finite(qmax), qmax, np.inf)[None, :]
    y0 = np.concatenate([np.asarray(scen.q0, dtype=float), np.zeros(2 * n)])
    ye = np.concatenate([np.asarray(scen.qe, dtype=float), np.zeros(2 * n)])
    lbx[iy[0]] = ubx[iy[0]] = y0
    lbx[iy[N]] = ubx[iy[N]] = ye
    lbx[ite] = 1e-3
    lbx, ubx = lbx / scale, ubx / scale
    ip_opts = {
        "tol": tol, "print_level": print_level, "max_iter": max_iter, "linear_solver": "mumps",
        "hessian_approximation": "exact", "mu_strategy": mu_strategy,
    }
    ip_opts.update(ipopt_options or {})
    opts = {"print_time": False, "ipopt": ip_opts}
    if jit:
        opts.update({"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O1"], "verbose": False}})
    solver = ca.nlpsol("ipopt_waiter", "ipopt", {"x": z, "f": f, "g": g}, opts)
    return IpoptModel(solver, lbx, ubx, lbg, ubg, scale, n, N, time.perf_counter() - t0)


def pack(model: IpoptModel, s, v) -> np.ndarray:
    """Scaled decision vector from jaxwaiter's node states s [N+1, 3n+1] and controls v [N, n]."""
    n, N = model.n, model.N
    iy, iv, ite, _ = _layout(n, N)
    x = np.zeros(model.scale.shape)
    s, v = np.asarray(s, dtype=float), np.asarray(v, dtype=float)
    x[iy] = s[:, : 3 * n]
    x[iv] = v
    x[ite] = s[:, 3 * n]
    return x / model.scale


def solve(model: IpoptModel, s, v) -> dict:
    """Solve from jaxwaiter's normalised initial guess (s [N+1, 3n+1], v [N, n]); returns t_e,
    status, iterations, wall time and the optimum (s, v) in jaxwaiter's variables."""
    n, N = model.n, model.N
    z0 = np.clip(pack(model, s, v), model.lbx, model.ubx)
    t0 = time.perf_counter()
    out = model.solver(x0=z0, lbx=model.lbx, ubx=model.ubx, lbg=model.lbg, ubg=model.ubg)
    wall = time.perf_counter() - t0
    st = model.solver.stats()
    x = np.asarray(out["x"]).ravel() * model.scale
    iy, iv, ite, _ = _layout(n, N)
    s_opt = np.concatenate([x[iy], x[ite][:, None]], axis=1)
    g = np.asarray(out["g"]).ravel()
    viol = float(max(np.max(g - model.ubg, initial=0.0), np.max(model.lbg - g, initial=0.0)))
    iters = int(st.get("iter_count", -1))
    evals = {k[len("t_wall_"):]: float(st[k]) for k in st if k.startswith("t_wall_nlp_")}
    return {
        "t_e": float(x[ite[0]]),
        "success": bool(st.get("success", False)),
        "return_status": str(st.get("return_status")),
        "iterations": iters,
        "solve_time_s": wall,
        "per_iteration_s": wall / max(iters, 1),
        "function_eval_s": evals,
        "max_violation": viol,
        "s": s_opt,
        "v": x[iv],
    }
