"""Dense KKT solve of the damped, equality-constrained QP that a Riccati step solves: the
reference for ``solver/riccati.py`` and ``solver/riccati_parallel.py``.

Shapes: N stages, ns states, nv controls; stage Hessians h_ss [N+1, ns, ns], h_sv [N, ns, nv],
h_vv [N, nv, nv], gradients g_s [N+1, ns], g_v [N, nv]; dynamics a [ns, ns] or [N, ns, ns], b
[ns, nv] or [N, ns, nv]; defects [N, ns]; the fixed initial components take the values
ds0_fixed, the free ones are damped by reg_free."""

import numpy as np


def dense_step(model, a, b, defects, ds0_fixed, reg_v, reg_free, free):
    """(ds [N+1, ns], dv [N, nv]): the stationary point of the damped QP from one dense KKT solve
    (numpy); ``free``: indices of the free initial components (the others are fixed)."""
    n_stages, ns, nv = np.shape(model.h_sv)
    free = np.asarray(free, dtype=int)
    fixed = np.setdiff1d(np.arange(ns), free)
    a = np.broadcast_to(np.asarray(a), (n_stages, ns, ns))
    b = np.broadcast_to(np.asarray(b), (n_stages, ns, nv))
    nx = (n_stages + 1) * ns + n_stages * nv
    hess, grad = np.zeros((nx, nx)), np.zeros(nx)
    s_idx = lambda k: slice(k * ns, (k + 1) * ns)  # noqa: E731
    v_idx = lambda k: slice((n_stages + 1) * ns + k * nv, (n_stages + 1) * ns + (k + 1) * nv)  # noqa: E731
    for k in range(n_stages + 1):
        hess[s_idx(k), s_idx(k)] += np.asarray(model.h_ss[k])
        grad[s_idx(k)] += np.asarray(model.g_s[k])
    for k in range(n_stages):
        hess[s_idx(k), v_idx(k)] += np.asarray(model.h_sv[k])
        hess[v_idx(k), s_idx(k)] += np.asarray(model.h_sv[k]).T
        hess[v_idx(k), v_idx(k)] += np.asarray(model.h_vv[k]) + np.diag(np.asarray(reg_v))
        grad[v_idx(k)] += np.asarray(model.g_v[k])
    hess[np.ix_(free, free)] += np.diag(np.asarray(reg_free))
    rows, rhs = [], []
    for k in range(n_stages):  # ds_{k+1} - A_k ds_k - B_k dv_k = d_k
        e = np.zeros((ns, nx))
        e[:, s_idx(k + 1)] = np.eye(ns)
        e[:, s_idx(k)] = -a[k]
        e[:, v_idx(k)] = -b[k]
        rows.append(e)
        rhs.append(np.asarray(defects[k]))
    e = np.zeros((fixed.size, nx))
    e[np.arange(fixed.size), fixed] = 1.0
    rows.append(e)
    rhs.append(np.asarray(ds0_fixed))
    eq, beq = np.concatenate(rows), np.concatenate(rhs)
    kkt = np.block([[hess, eq.T], [eq, np.zeros((eq.shape[0], eq.shape[0]))]])
    sol = np.linalg.solve(kkt, np.concatenate([-grad, beq]))[:nx]
    return sol[: (n_stages + 1) * ns].reshape(n_stages + 1, ns), sol[(n_stages + 1) * ns :].reshape(n_stages, nv)
