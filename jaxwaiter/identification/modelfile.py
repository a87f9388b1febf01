"""A model file of the identified robot that ``load_robot`` and a scenario's ``robot.file`` load.

Only base parameters are identifiable; the solver needs a full, physically consistent robot.
``consistent_parameters`` fits the consistent standard parameter vector p to the data:

    minimise  F(p) = || R (K p - p_b) ||^2
                     + prior sum_links [ tr(J_nom^-1 J(p)) - log det(J_nom^-1 J(p)) - 4 ]
                     + prior sum_{fv, fc, ia} [ f / s_f - log(f / s_f) - 1 ]

with K the base map, p_b the weighted least-squares estimate and R its root information
(R^T R = W_b^T Sigma^-1 W_b, ``Identification.root_information``): the first term is exactly
how much the weighted squared torque residual of all samples grows from the base estimate's
(chi2 increase, dimensionless), so the fit is a fit to the data, not to poorly determined
numbers. J(p) is a link's 4x4 pseudo-inertia [[Sigma_o, h], [h^T, m]] (Sigma_o = tr(I_o)/2 1 -
I_o, the second moment of its mass about the link origin; linear in p); it is positive
definite exactly for a body of positive density (m > 0, the inertia about the COM meets the
triangle inequalities strictly, what MuJoCo's compiler requires; Wensing, Kim and Slotine
2017). The second term is the LogDet (Bregman) divergence from the nominal link (Lee, Wensing
and Park 2020): zero at the nominal, a barrier at every singular J, convex; the third the same
for viscous and Coulomb friction and armature against their scales s_f (|nominal| or a
fraction of tau_max), so they stay > 0. With ``prior`` = 1e-2 a 20 % change of every parameter
costs ~1e-3 in chi2: the prior only settles what the data leave open, and keeps every link a
body of positive volume when the data would flatten one.

F is strictly convex on the open set of consistent p, so it has one minimum; Newton's method
with a backtracking line search that stays inside the set (Cholesky of every J) reaches it,
started from the nominal model, until the Newton decrement g^T H^-1 g / 2 (the decrease a
further Newton step predicts, chi2 units) is below 1e-9 (``converged``).

chi2 increase against its expected value: if the true arm is physical and the model
structure right, the increase at the best consistent p is at most that of the true p, a
chi-square variable with r degrees of freedom. ``chi2_limit`` is its 99.9 % quantile; above
it, consistency costs more than noise explains (``reproduces_data`` False): the model file
fits worse than the base estimate, and the report and the CLI say so.

``write_mjcf`` writes that robot as MJCF with full float64 precision: one body per link
(pose, joint axis and anchor, range, damping, frictionloss, armature, actuatorfrcrange, the
lumped inertial), the EE body, the jaxwaiter limit numerics, and gravity as MuJoCo's
``<option gravity>`` (``load_robot`` takes gravity as an argument, -9.81 m/s^2 along z by
default, as for any robot file). Loading the file gives
the same ``Robot`` (standard parameters equal to round-off), so the identified torques are
reproduced; ``check_model_file`` measures this.
"""

from __future__ import annotations

import datetime
from typing import Any

import jax.numpy as jnp
import numpy as np
import scipy.linalg
import scipy.stats

from .._pytree import pytree_dataclass, replace, static_field
from ..model.robot import HINGE, Robot
from .base import BaseParameters
from .regressor import (
    N_PER_JOINT,
    inertial_to_physical,
    parameter_names,
    standard_parameters,
)

_FLOORS = np.array([1e-2, 1e-3, 1e-3, 1e-3, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-2, 1e-2, 1e-4])
"""Scale floors per parameter kind (kg, kg m, kg m^2, N m s/rad, N m, kg m^2)."""

_JOINT_FLOORS = np.array([0.05, 0.05, 0.01])
"""Scale floors of fv, fc, ia per unit of the joint's tau_max (s/rad, 1, s^2/rad): a nominal
model without friction must not pull the fit towards none."""


def _scales(robot: Robot, p_nom) -> np.ndarray:
    """Per-parameter scale s [P] of the prior: |p_nom| or the floor of its kind."""
    n = robot.n_joints
    floors = np.tile(_FLOORS, (n, 1))
    tau_max = np.asarray(robot.tau_max, float)
    fin = np.isfinite(tau_max)
    floors[fin, 10:] = np.maximum(floors[fin, 10:], _JOINT_FLOORS[None, :] * tau_max[fin, None])
    return np.maximum(np.abs(np.asarray(p_nom)), floors.reshape(-1))

CHI2_QUANTILE = 0.999
"""Quantile of chi-square(r) above which the consistent fit's chi2 increase is beyond noise."""


def pseudo_inertia(p, n: int):
    """[n, 4, 4] pseudo-inertia matrices of the links of the standard parameters p [P]."""
    b = jnp.asarray(p).reshape(n, N_PER_JOINT)
    m, h = b[:, 0], b[:, 1:4]
    xx, xy, xz, yy, yz, zz = (b[:, 4 + k] for k in range(6))
    i_o = jnp.stack([jnp.stack([xx, xy, xz], -1), jnp.stack([xy, yy, yz], -1), jnp.stack([xz, yz, zz], -1)], axis=1)
    tr = xx + yy + zz
    sig = 0.5 * tr[:, None, None] * jnp.eye(3)[None] - i_o
    top = jnp.concatenate([sig, h[:, :, None]], axis=2)
    bot = jnp.concatenate([h[:, None, :], m[:, None, None]], axis=2)
    return jnp.concatenate([top, bot], axis=1)


@pytree_dataclass
class ConsistentParameters:
    """A physically consistent standard parameter set fitted to identified base parameters."""

    p: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[P] standard parameters (``regressor`` ordering)."""
    consistent: bool = static_field(default=False)
    """True when every link's pseudo-inertia is positive definite and fv, fc, ia >= 0."""
    min_eig: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[n] smallest pseudo-inertia eigenvalue of each link (> 0: physical) (kg m^2)."""
    base_error: float = static_field(default=np.nan)
    """max |K p - p_b| / std(p_b) (dimensionless: base-parameter error in standard deviations)."""
    distance: float = static_field(default=np.nan)
    """|| (p - p_nom) / s || (dimensionless; s: |p_nom| or a floor per kind)."""
    mode: str = static_field(default="fitted to the data")
    """How p was chosen."""
    chi2: float = static_field(default=np.nan)
    """||R (K p - p_b)||^2: growth of the weighted squared torque residual over the base estimate's."""
    chi2_limit: float = static_field(default=np.nan)
    """The ``CHI2_QUANTILE`` quantile of chi-square(r): the largest growth noise explains."""
    converged: bool = static_field(default=False)
    """True when the solver stopped on its convergence test (not on its iteration limit)."""
    iterations: int = static_field(default=0)
    """Newton steps taken."""
    optimality: float = static_field(default=np.nan)
    """Newton decrement at the solution: the decrease a further step predicts (chi2 units)."""

    @property
    def reproduces_data(self) -> bool:
        """Consistent, converged, and its chi2 increase within what noise explains."""
        return bool(self.consistent and self.converged and self.chi2 <= self.chi2_limit)


def _pseudo_inertia_basis() -> np.ndarray:
    """[10, 4, 4] E_k with J = sum_k p_k E_k over a link's 10 inertial parameters."""
    return np.stack([np.asarray(pseudo_inertia(np.eye(N_PER_JOINT)[k], 1))[0] for k in range(10)])


def _lift(p_nom, n: int, rel_floor: float = 1e-4) -> np.ndarray:
    """p_nom with every link made a body of positive volume (mass >= 1e-3 kg, eigenvalues of the
    second moment about the COM per unit mass >= rel_floor of the largest or (1 cm)^2)."""
    b = np.array(p_nom, float).reshape(n, N_PER_JOINT)
    for i in range(n):
        m = max(b[i, 0], 1e-3)
        c = b[i, 1:4] / b[i, 0] if b[i, 0] > 0 else np.zeros(3)
        J = np.asarray(pseudo_inertia(b[i], 1))[0]
        sig_c = J[:3, :3] / max(b[i, 0], 1e-300) - np.outer(c, c) if b[i, 0] > 0 else np.zeros((3, 3))
        lam, V = np.linalg.eigh(0.5 * (sig_c + sig_c.T))
        lam = np.maximum(lam, max(rel_floor * max(lam[-1], 0.0), 1e-4))
        sig_o = m * (V @ np.diag(lam) @ V.T + np.outer(c, c))
        i_o = np.trace(sig_o) * np.eye(3) - sig_o
        b[i, 0], b[i, 1:4] = m, m * c
        b[i, 4:10] = i_o[0, 0], i_o[0, 1], i_o[0, 2], i_o[1, 1], i_o[1, 2], i_o[2, 2]
    return b.reshape(-1)


@pytree_dataclass
class NewtonResult:
    """Result of ``_newton``."""

    p: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[P] minimiser."""
    converged: bool = static_field(default=False)
    """True when the Newton decrement fell below the tolerance."""
    iterations: int = static_field(default=0)
    """Newton steps taken."""
    decrement: float = static_field(default=np.nan)
    """g^T H^-1 g / 2 at the returned p (chi2 units)."""


def _newton(p0, n, H_data, g_data, prior, J_nom_inv, f_scale, *, tol=1e-9, max_iterations=200) -> NewtonResult:
    """Minimise the module docstring's F(p) = p^T H_data p / 2 + g_data^T p + priors from p0
    (consistent) by damped Newton steps that stay consistent."""
    E = _pseudo_inertia_basis()  # [10, 4, 4]
    P = n * N_PER_JOINT
    lin = np.array([[i * N_PER_JOINT + k for k in range(10)] for i in range(n)])
    fri = np.array([[i * N_PER_JOINT + k for k in range(10, 13)] for i in range(n)]).reshape(-1)
    fs = np.asarray(f_scale, float)

    def value(p):
        J = np.einsum("nk,kab->nab", p[lin], E)
        try:
            ld = 2.0 * np.sum(np.log(np.diagonal(np.linalg.cholesky(J), axis1=1, axis2=2)))
        except np.linalg.LinAlgError:
            return np.inf
        f = p[fri]
        if np.any(f <= 0):
            return np.inf
        data = 0.5 * p @ H_data @ p + g_data @ p
        pri = np.sum(np.einsum("nab,nba->n", J_nom_inv, J)) - ld + np.sum(f / fs - np.log(f / fs))
        return data + prior * pri

    def derivatives(p):
        J = np.einsum("nk,kab->nab", p[lin], E)
        Ji = np.linalg.inv(J)
        g = H_data @ p + g_data
        H = H_data.copy()
        for i in range(n):
            M = Ji[i] @ E  # [10, 4, 4] J^-1 E_k
            g[lin[i]] += prior * np.einsum("kab,ba->k", E, J_nom_inv[i] - Ji[i])
            H[np.ix_(lin[i], lin[i])] += prior * np.einsum("kab,lba->kl", M, M)
        f = p[fri]
        g[fri] += prior * (1.0 / fs - 1.0 / f)
        H[fri, fri] += prior / f**2
        return g, H

    p = np.array(p0, float)
    F = value(p)
    dec = np.inf
    for it in range(1, max_iterations + 1):
        g, H = derivatives(p)
        d = np.sqrt(np.maximum(np.diag(H), 1e-300))
        Hs = H / d[:, None] / d[None, :]
        step = -scipy.linalg.cho_solve(scipy.linalg.cho_factor(Hs + 1e-14 * np.eye(P)), g / d) / d
        dec = float(-g @ step) / 2.0
        if dec <= tol:
            return NewtonResult(p=p, converged=True, iterations=it - 1, decrement=dec)
        t = 1.0
        while True:
            F_new = value(p + t * step)
            if F_new <= F + 0.25 * t * float(g @ step):
                break
            t *= 0.5
            if t < 1e-20:
                return NewtonResult(p=p, converged=False, iterations=it, decrement=dec)
        p, F = p + t * step, F_new
    return NewtonResult(p=p, converged=False, iterations=max_iterations, decrement=dec)


def consistent_parameters(
    robot: Robot, base: BaseParameters, values, information=None, prior: float = 1e-2,
    max_iterations: int = 200, root_information=None,
) -> ConsistentParameters:
    """The physically consistent standard parameters that best fit the data behind the base
    estimate ``values`` [r] (module docstring). ``root_information`` [r, r] (R, R^T R = the
    information matrix; ``Identification.root_information``) or ``information`` [r, r] weights
    the base parameters as the data determine them (default: values known to 1e-6 relative).
    ``prior`` weighs the pull towards the nominal model (chi2 units)."""
    n = robot.n_joints
    values = np.asarray(values, float)
    r = values.size
    if root_information is not None:
        R = np.asarray(root_information, float)
        info = R.T @ R
    else:
        if information is None:
            information = np.diag(1.0 / (1e-6 * np.maximum(np.abs(values), 1e-6)) ** 2)
        info = 0.5 * (np.asarray(information, float) + np.asarray(information, float).T)
        lam, V = np.linalg.eigh(info)
        R = np.sqrt(np.maximum(lam, 0.0))[:, None] * V.T
    K = np.asarray(base.K)
    p_nom = np.asarray(standard_parameters(robot), float)
    s = _scales(robot, p_nom)
    p0 = _lift(p_nom, n)
    b0 = p0.reshape(n, N_PER_JOINT)
    b0[:, 10:] = s.reshape(n, N_PER_JOINT)[:, 10:]  # the friction prior's minimum
    J_nom_inv = np.linalg.inv(np.asarray(pseudo_inertia(p0, n)))
    KR = R @ K
    H_data = 2.0 * KR.T @ KR
    g_data = -2.0 * KR.T @ (R @ values)
    sol = _newton(b0.reshape(-1), n, H_data, g_data, float(prior), J_nom_inv,
                  s.reshape(n, N_PER_JOINT)[:, 10:].reshape(-1), max_iterations=int(max_iterations))
    p = sol.p
    lam = np.linalg.eigvalsh(np.asarray(pseudo_inertia(p, n)))[:, 0]
    e = KR @ p - R @ values
    std = _std_from_root(R)
    return ConsistentParameters(
        p=p, consistent=_is_consistent(p, n), min_eig=lam,
        base_error=float(np.max(np.abs(K @ p - values) / std)),
        distance=float(np.linalg.norm((p - p_nom) / s)), mode="fitted to the data", chi2=float(e @ e),
        chi2_limit=float(scipy.stats.chi2.ppf(CHI2_QUANTILE, r)), converged=sol.converged,
        iterations=sol.iterations, optimality=sol.decrement,
    )


def _std_from_root(R) -> np.ndarray:
    """Standard deviations sqrt(diag((R^T R)^-1)) (inf where R is singular)."""
    _, sv, vt = np.linalg.svd(R)
    inv = 1.0 / np.maximum(sv, 1e-300) ** 2
    return np.sqrt(np.einsum("ki,k,ki->i", vt, inv, vt))


def _is_consistent(p, n) -> bool:
    lam = np.linalg.eigvalsh(np.asarray(pseudo_inertia(p, n)))[:, 0]
    fr = np.asarray(p).reshape(n, N_PER_JOINT)[:, 10:]
    return bool(np.all(lam > 0) and np.all(fr >= 0))


def robot_with_parameters(robot: Robot, p) -> Robot:
    """A copy of ``robot`` with the standard parameters p [P] (masses must be > 0)."""
    n = robot.n_joints
    m, c, i_c = inertial_to_physical(jnp.asarray(p), n)
    b = jnp.asarray(p).reshape(n, N_PER_JOINT)
    return replace(robot, mass=m, com=c, inertia=0.5 * (i_c + jnp.swapaxes(i_c, 1, 2)), damping=b[:, 10], coulomb=b[:, 11], armature=b[:, 12])


def _f(x) -> str:
    return " ".join(f"{float(v):.17g}" for v in np.atleast_1d(np.asarray(x, float)))


def _quat(rot) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(rot, float).reshape(-1))
    return q


def robot_to_mjcf(robot: Robot, header: str = "") -> str:
    """MJCF text of ``robot`` (full precision); ``header`` goes into a leading XML comment."""
    lim = robot.limits()
    n = robot.n_joints
    out = []
    if header:
        out.append("<!--\n" + header.replace("--", "- -").rstrip() + "\n-->")
    out += [f'<mujoco model="{robot.name.replace(":", "_")}_identified">', '  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>']
    out.append(f'  <option gravity="{_f(robot.gravity)}"/>')
    custom = [(k, lim[k]) for k in ("qd_max", "qdd_max", "qddd_max", "tau_max") if np.all(np.isfinite(lim[k]))]
    if custom:
        out.append("  <custom>")
        out += [f'    <numeric name="jaxwaiter_{k}" data="{_f(v)}"/>' for k, v in custom]
        out.append("  </custom>")
    out.append("  <worldbody>")
    ind = "    "
    for j in range(n):
        c = np.asarray(robot.com[j])
        ic = np.asarray(robot.inertia[j])
        full = [ic[0, 0], ic[1, 1], ic[2, 2], ic[0, 1], ic[0, 2], ic[1, 2]]
        jt = "hinge" if robot.joint_types[j] == HINGE else "slide"
        attrs = (
            f'name="{robot.joint_names[j]}" type="{jt}" pos="{_f(robot.joint_anchor[j])}" axis="{_f(robot.joint_axes[j])}" '
            f'damping="{float(robot.damping[j]):.17g}" frictionloss="{float(robot.coulomb[j]):.17g}" armature="{float(robot.armature[j]):.17g}"'
        )
        if np.isfinite(lim["q_min"][j]) and np.isfinite(lim["q_max"][j]):
            attrs += f' range="{lim["q_min"][j]:.17g} {lim["q_max"][j]:.17g}"'
        if np.isfinite(lim["tau_max"][j]):
            attrs += f' actuatorfrcrange="{-lim["tau_max"][j]:.17g} {lim["tau_max"][j]:.17g}"'
        out += [
            f'{ind}<body name="{robot.link_names[j]}" pos="{_f(robot.link_pos[j])}" quat="{_f(_quat(robot.link_rot[j]))}">',
            f'{ind}  <inertial pos="{_f(c)}" mass="{float(robot.mass[j]):.17g}" fullinertia="{_f(full)}"/>',
            f"{ind}  <joint {attrs}/>",
        ]
        ind += "  "
    if robot.ee_link and robot.ee_link != robot.link_names[-1]:
        out.append(f'{ind}<body name="{robot.ee_link}" pos="{_f(robot.ee_pos)}" quat="{_f(_quat(robot.ee_rot))}"/>')
    for _ in range(n):
        ind = ind[:-2]
        out.append(f"{ind}</body>")
    out += ["  </worldbody>", "</mujoco>"]
    return "\n".join(out) + "\n"


def model_header(robot: Robot, base: BaseParameters, values, std, data_source: str = "") -> str:
    """A readable provenance comment: source model, data, and the identified base parameters."""
    lines = [
        "jaxwaiter identified model (jaxwaiter identify): a physically consistent standard",
        "parameter set, closest to the nominal model, that reproduces the identified base parameters.",
        f"nominal model: {robot.source or robot.name}",
        f"data: {data_source}" if data_source else "",
        f"written: {datetime.datetime.now(datetime.UTC).isoformat(timespec='seconds')}",
        f"coulomb_eps used: {float(robot.coulomb_eps):g} rad/s (pass the same to load_robot / the scenario)",
        "base parameters (value +- std):",
    ]
    for nm, v, sd in zip(base.names, np.asarray(values), np.asarray(std)):
        lines.append(f"  {v:+.6g} +- {sd:.2g}   {nm}")
    return "\n".join(x for x in lines if x)


def write_mjcf(robot: Robot, path: str, header: str = "") -> str:
    """Write ``robot`` as an MJCF file at ``path``; returns the path."""
    import os

    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(robot_to_mjcf(robot, header))
    return path


def check_model_file(path: str, robot: Robot, p) -> dict[str, Any]:
    """Load ``path`` back with ``load_robot`` and compare its standard parameters with p [P]:
    max absolute difference and the largest relative to |p|. Returns the loaded robot too."""
    from ..model.loader import load_robot

    loaded = load_robot(path, ee_link=robot.ee_link or None, coulomb_eps=float(robot.coulomb_eps), gravity=np.asarray(robot.gravity))
    pl = np.asarray(standard_parameters(loaded))
    p = np.asarray(p)
    d = np.abs(pl - p)
    return {
        "robot": loaded,
        "max_abs": float(np.max(d)),
        "max_rel": float(np.max(d / np.maximum(np.abs(p), 1e-9))),
        "names_match": list(loaded.joint_names) == list(robot.joint_names),
        "worst": parameter_names(robot)[int(np.argmax(d))],
    }


def mujoco_torques(path: str, robot: Robot, q, qd, qdd) -> np.ndarray:
    """Joint torques [S, n] of the model file ``path`` compiled by C MuJoCo: mj_inverse at
    q, qd, qdd [S, n] of the chain joints of ``robot`` (frictionloss set to 0: MuJoCo treats it
    as a constraint) plus frictionloss * tanh(qd / coulomb_eps), jaxwaiter's Coulomb term."""
    import mujoco

    from ..model.loader import compile_model

    model = compile_model(path)[0]
    jid = [model.joint(nm).id for nm in robot.joint_names]
    qa, da = model.jnt_qposadr[jid], model.jnt_dofadr[jid]
    coulomb = np.array(model.dof_frictionloss[da])
    model.dof_frictionloss[:] = 0.0
    d = mujoco.MjData(model)
    q, qd, qdd = (np.asarray(x, float) for x in (q, qd, qdd))
    out = np.zeros_like(q)
    eps = float(robot.coulomb_eps)
    for k in range(q.shape[0]):
        d.qpos[:] = model.qpos0
        d.qvel[:] = 0.0
        d.qacc[:] = 0.0
        d.qpos[qa], d.qvel[da], d.qacc[da] = q[k], qd[k], qdd[k]
        mujoco.mj_inverse(model, d)
        out[k] = d.qfrc_inverse[da] + coulomb * np.tanh(qd[k] / eps)
    return out
