"""CasADi + Ipopt oracle: the one-joint time-optimal problem with a pendulum payload (the
nonlinear stage-dynamics test of tests/test_stage_dynamics.py), modelled from scratch.

State in normalised time tau = t / t_e: s = (q, q', q'', t_e, phi, phi'), control v = q''';
phi'' = -t_e^2 (g/L) sin(phi) - c t_e phi' - (r/L) q'' cos(phi); each interval of length 1/N
integrated by ``sub`` classical RK4 steps. Constraints: q in [q_min, q_max], |q' / t_e| <= qd_max,
|I q'' / t_e^2| <= tau_max, |phi| <= phi_max at the nodes; |v / t_e^3| <= qddd_max per interval;
(q, q', q'')_N = (q_goal, 0, 0) and, with ``terminal``, (phi, phi')_N = 0. Objective
t_e + (k / N) sum v^2 / t_e^5.

inputs.npz: N, sub, k, g_l, c, r_l, phi_max, q_goal, q_min, q_max, qd_max, qddd_max, inertia,
tau_max, terminal, s0 [N+1, 6], v0 [N]. outputs.npz: t_e, s [N+1, 6], v [N], success.
"""

import os
import sys

import numpy as np


def main(tmp: str) -> None:
    import casadi as ca

    with np.load(os.path.join(tmp, "inputs.npz")) as f:
        p = {k: f[k] for k in f.files}
    N, sub = int(p["N"]), int(p["sub"])
    g_l, c, r_l = float(p["g_l"]), float(p["c"]), float(p["r_l"])

    def rhs(x, v):
        q, qp, qpp, te, phi, phip = (x[i] for i in range(6))
        phipp = -te**2 * g_l * ca.sin(phi) - c * te * phip - r_l * qpp * ca.cos(phi)
        return ca.vertcat(qp, qpp, v, 0, phip, phipp)

    def step(x, v):
        h = 1.0 / N / sub
        for _ in range(sub):
            k1 = rhs(x, v)
            k2 = rhs(x + h / 2 * k1, v)
            k3 = rhs(x + h / 2 * k2, v)
            k4 = rhs(x + h * k3, v)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    opti = ca.Opti()
    S = opti.variable(6, N + 1)
    V = opti.variable(1, N)
    te = S[3, 0]
    opti.subject_to(S[[0, 1, 2, 4, 5], 0] == 0)
    for k in range(N):
        opti.subject_to(S[:, k + 1] == step(S[:, k], V[0, k]))
        opti.subject_to(opti.bounded(-float(p["qddd_max"]), V[0, k] / te**3, float(p["qddd_max"])))
    for k in range(N + 1):
        x = S[:, k]
        opti.subject_to(opti.bounded(float(p["q_min"]), x[0], float(p["q_max"])))
        opti.subject_to(opti.bounded(-float(p["qd_max"]), x[1] / te, float(p["qd_max"])))
        opti.subject_to(opti.bounded(-float(p["tau_max"]), float(p["inertia"]) * x[2] / te**2, float(p["tau_max"])))
        opti.subject_to(opti.bounded(-float(p["phi_max"]), x[4], float(p["phi_max"])))
    opti.subject_to(S[0, N] == float(p["q_goal"]))
    opti.subject_to(S[1:3, N] == 0)
    if int(p["terminal"]):
        opti.subject_to(S[4:6, N] == 0)
    opti.subject_to(te >= 0.1)
    opti.minimize(te + float(p["k"]) / N * ca.sumsqr(V) / te**5)
    opti.set_initial(S, p["s0"].T)
    opti.set_initial(V, p["v0"].reshape(1, N))
    opti.solver("ipopt", {"print_time": False}, {"tol": 1e-12, "acceptable_tol": 1e-12, "constr_viol_tol": 1e-12, "max_iter": 3000, "print_level": 0})
    try:
        sol = opti.solve()
        ok, val = True, sol.value
    except RuntimeError:
        ok, val = False, opti.debug.value
    np.savez(os.path.join(tmp, "outputs.npz"), t_e=float(val(te)), s=np.asarray(val(S)).T, v=np.asarray(val(V)).ravel(), success=ok)


if __name__ == "__main__":
    main(sys.argv[1])
