"""The paper's method as a reference: CasADi + Ipopt, multiple shooting, N intervals, RK4.

Robot dynamics and cup wrenches are written as CasADi expressions from the *same* robot
arrays as jaxwaiter (``Robot`` fields), in physical time (state x = (q, qd, qdd), control
u = jerk, h = t_e / N a decision variable), with the same normalised constraints and the same
smoothing (sqrt with eps inside, tanh Coulomb friction). Used by ``bench_solve.py``.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

G_REF = 9.81


def _rot(axis, angle):
    k = ca.skew(ca.DM(axis))
    return ca.DM.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * (k @ k)


def contact_rows(scen, c: int, w, eps: float = 1e-6) -> list:
    """The four normalised contact conditions (lift, slip, tip, twist; each holds where <= 0) of
    cup c from its wrench rows w [6, ...]: the same as jaxwaiter.dynamics.contact.contact_margins
    under the scenario's contact model (scen.contact_model: "coupled" adds |M_z| / ((2/3) r0) to
    the slip condition's |f_t|, "paper" keeps the conditions separate)."""
    cups = scen.cups
    m, r0, mu = float(cups.mass[c]), float(cups.footprint_radius[c]), float(cups.mu0[c])
    coupling = float(scen.slip_twist_coupling)
    fs, ms = m * G_REF, m * G_REF * r0
    twist_use = ca.sqrt(w[5, :] ** 2 + (eps * ms) ** 2) / (2.0 / 3.0 * r0)
    return [
        -w[2, :] / fs,
        (ca.sqrt(w[0, :] ** 2 + w[1, :] ** 2 + (eps * fs) ** 2) + coupling * twist_use - mu * w[2, :]) / fs,
        (ca.sqrt(w[3, :] ** 2 + w[4, :] ** 2 + (eps * ms) ** 2) - r0 * w[2, :]) / ms,
        (ca.sqrt(w[5, :] ** 2 + (eps * ms) ** 2) - 2.0 / 3.0 * mu * r0 * w[2, :]) / ms,
    ]


def node_function(scen) -> ca.Function:
    """CasADi Function (q, qd, qdd) -> (tau [n], wrench [6k]) of the scenario's robot and cups."""
    r = scen.robot
    n = r.n_joints
    q, qd, qdd = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
    A = lambda x: np.asarray(x, dtype=float)  # noqa: E731
    link_pos, link_rot, anchor = A(r.link_pos), A(r.link_rot), A(r.joint_anchor)
    mass, com, inertia = A(r.mass), A(r.com), A(r.inertia)
    grav = A(r.gravity)
    rots, poss = [], []
    for i in range(n):
        ax = np.asarray(r.joint_axes[i])
        if r.joint_types[i] == "hinge":
            rj = _rot(ax, q[i])
            r_loc = ca.DM(link_rot[i]) @ rj
            p_loc = ca.DM(link_pos[i]) + ca.DM(link_rot[i]) @ (ca.DM(anchor[i]) - rj @ ca.DM(anchor[i]))
        else:
            r_loc = ca.DM(link_rot[i])
            p_loc = ca.DM(link_pos[i]) + ca.DM(link_rot[i]) @ (ca.DM(ax) * q[i])
        if i == 0:
            rots.append(r_loc)
            poss.append(p_loc)
        else:
            rots.append(rots[-1] @ r_loc)
            poss.append(poss[-1] + rots[-2] @ p_loc)
    # spatial RNEA, world frame (as jaxwaiter.dynamics)
    def crm(v, m):
        return ca.vertcat(ca.cross(v[:3], m[:3]), ca.cross(v[:3], m[3:]) + ca.cross(v[3:], m[:3]))

    def crf(v, f):
        return ca.vertcat(ca.cross(v[:3], f[:3]) + ca.cross(v[3:], f[3:]), ca.cross(v[:3], f[3:]))

    def sp_inertia(m, c, ic):
        cx = ca.skew(c)
        return ca.vertcat(ca.horzcat(ic - m * cx @ cx, m * cx), ca.horzcat(-m * cx, m * ca.DM.eye(3)))

    S = []
    for i in range(n):
        z = rots[i] @ ca.DM(np.asarray(r.joint_axes[i]))
        if r.joint_types[i] == "hinge":
            c = poss[i] + rots[i] @ ca.DM(anchor[i])
            S.append(ca.vertcat(z, ca.cross(c, z)))
        else:
            S.append(ca.vertcat(ca.DM.zeros(3), z))
    tray_rot_loc = A(r.ee_rot) @ A(r.tray_rot)
    tray_pos_loc = A(r.ee_pos) + A(r.ee_rot) @ A(r.tray_pos)
    rt = rots[-1] @ ca.DM(tray_rot_loc)
    pt = poss[-1] + rots[-1] @ ca.DM(tray_pos_loc)
    inert = []
    for i in range(n):
        c = poss[i] + rots[i] @ ca.DM(com[i])
        inert.append(sp_inertia(mass[i], c, rots[i] @ ca.DM(inertia[i]) @ rots[i].T))
    cups = scen.cups
    k = scen.n_cups
    for j in range(k):
        comj = np.concatenate([A(cups.position[j]), [float(cups.com_height[j])]])
        c = pt + rt @ ca.DM(comj)
        inert[-1] = inert[-1] + sp_inertia(float(cups.mass[j]), c, rt @ ca.DM(A(cups.inertia[j])) @ rt.T)
    v = ca.DM.zeros(6)
    a = ca.vertcat(ca.DM.zeros(3), ca.DM(-grav))
    vs, as_ = [], []
    for i in range(n):
        v = v + S[i] * qd[i]
        a = a + S[i] * qdd[i] + crm(v, S[i] * qd[i])
        vs.append(v)
        as_.append(a)
    f = [inert[i] @ as_[i] + crf(vs[i], inert[i] @ vs[i]) for i in range(n)]
    tau = [None] * n
    for i in reversed(range(n)):
        tau[i] = ca.dot(S[i], f[i])
        if i > 0:
            f[i - 1] = f[i - 1] + f[i]
    tau = ca.vertcat(*tau) + ca.DM(A(r.armature)) * qdd + ca.DM(A(r.damping)) * qd + ca.DM(A(r.coulomb)) * ca.tanh(qd / float(r.coulomb_eps))
    wr = []
    vl, al = vs[-1], as_[-1]
    for j in range(k):
        comj = np.concatenate([A(cups.position[j]), [float(cups.com_height[j])]])
        c = pt + rt @ ca.DM(comj)
        d = rt @ ca.DM([0.0, 0.0, float(cups.com_height[j])])
        vp = vl[3:] + ca.cross(vl[:3], c)
        acc = al[3:] + ca.cross(al[:3], c) + ca.cross(vl[:3], vp)
        force = float(cups.mass[j]) * acc
        iw = rt @ ca.DM(A(cups.inertia[j])) @ rt.T
        mom = iw @ al[:3] + ca.cross(vl[:3], iw @ vl[:3]) + ca.cross(d, force)
        wr.append(ca.vertcat(rt.T @ force, rt.T @ mom))
    wr = ca.vertcat(*wr) if k else ca.DM.zeros(0)
    return ca.Function("node", [q, qd, qdd], [tau, wr])


def solve_ipopt(scen, x_init=None, tol: float = 1e-10, hessian: str = "exact", print_level: int = 0) -> dict:
    """Solve the scenario's OCP with Ipopt. ``x_init``: dict with t_e, q, qd, qdd [N+1, n], u [N, n]."""
    t_build = time.perf_counter()
    r = scen.robot
    n, N, k = r.n_joints, scen.N, scen.n_cups
    lim = {key: np.asarray(getattr(r, key), dtype=float) for key in ("q_min", "q_max", "qd_max", "qdd_max", "qddd_max", "tau_max")}
    inv = {key: np.where(np.isfinite(v), 1.0 / np.where(np.isfinite(v), v, 1.0), 0.0) for key, v in lim.items()}
    F = node_function(scen)
    opti = ca.Opti()
    X = opti.variable(3 * n, N + 1)
    U = opti.variable(n, N)
    T = opti.variable()
    h = T / N

    def f_ode(x, u):
        return ca.vertcat(x[n : 2 * n], x[2 * n :], u)

    for i in range(N):  # RK4 (exact for the triple integrator with constant jerk)
        x, u = X[:, i], U[:, i]
        k1 = f_ode(x, u)
        k2 = f_ode(x + h / 2 * k1, u)
        k3 = f_ode(x + h / 2 * k2, u)
        k4 = f_ode(x + h * k3, u)
        opti.subject_to(X[:, i + 1] == x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
    q0, qe = np.asarray(scen.q0), np.asarray(scen.qe)
    opti.subject_to(X[:, 0] == np.concatenate([q0, np.zeros(2 * n)]))
    opti.subject_to(X[:, N] == np.concatenate([qe, np.zeros(2 * n)]))
    Fm = F.map(N + 1)
    tau, wr = Fm(X[:n, :], X[n : 2 * n, :], X[2 * n :, :])
    for j in range(n):
        if np.isfinite(lim["q_max"][j]):
            opti.subject_to(opti.bounded(lim["q_min"][j], X[j, :], lim["q_max"][j]))
        opti.subject_to(opti.bounded(-1, X[n + j, :] * inv["qd_max"][j], 1))
        opti.subject_to(opti.bounded(-1, X[2 * n + j, :] * inv["qdd_max"][j], 1))
        opti.subject_to(opti.bounded(-1, U[j, :] * inv["qddd_max"][j], 1))
        opti.subject_to(opti.bounded(-1, tau[j, :] * inv["tau_max"][j], 1))
    for c in range(k):
        for row in contact_rows(scen, c, wr[6 * c : 6 * c + 6, :]):
            opti.subject_to(row <= 0)
    opti.subject_to(T >= 1e-3)
    opti.minimize(T + float(scen.k) * h * ca.sumsqr(U))
    if x_init is not None:
        opti.set_initial(T, float(x_init["t_e"]))
        opti.set_initial(X, np.concatenate([x_init["q"], x_init["qd"], x_init["qdd"]], axis=1).T)
        opti.set_initial(U, np.asarray(x_init["u"]).T)
    p_opts = {"print_time": False, "expand": True}
    s_opts = {"tol": tol, "print_level": print_level, "max_iter": 3000, "linear_solver": "mumps"}
    if hessian != "exact":
        s_opts["hessian_approximation"] = "limited-memory"
    opti.solver("ipopt", p_opts, s_opts)
    build = time.perf_counter() - t_build
    t0 = time.perf_counter()
    try:
        sol = opti.solve()
        ok = True
    except RuntimeError:
        sol = opti.debug
        ok = False
    wall = time.perf_counter() - t0
    stats = opti.stats()
    return {
        "contact_model": scen.contact_model,
        "t_e": float(sol.value(T)),
        "success": ok and stats.get("success", False),
        "return_status": stats.get("return_status"),
        "iterations": int(stats.get("iter_count", -1)),
        "solve_time_s": wall,
        "build_time_s": build,
        "q": np.asarray(sol.value(X))[:n].T,
    }
