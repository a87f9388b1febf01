"""A model file of the identified robot that ``load_robot`` and a scenario's ``robot.file`` load.

Only base parameters are identifiable; the solver needs a full, physically consistent robot.
``consistent_parameters`` picks the standard parameter vector p closest to the nominal one,

    minimise || (p - p_nom) / s ||^2   subject to   K p = p_b (exactly),
                                                   J_i(p) positive definite (every link),
                                                   fv, fc, ia >= 0,

(relaxed to the most likely consistent p given the estimate's covariance when the exact
problem has no solution, see ``consistent_parameters``) with s a per-parameter scale
(|p_nom| or a floor per kind), K the base map and J_i the 4x4
pseudo-inertia of link i, [[tr(I_o)/2 1 - I_o, h], [h^T, m]] (positive definite iff m > 0
and the inertia about the centre of mass meets the triangle inequalities strictly, what a
body of positive density has and MuJoCo's compiler requires). K p = p_b is kept exactly by
writing p on the affine solution set (minimum-norm point plus a null-space basis); the
consistency conditions enter as a quadratic penalty on eigenvalues below ``margin`` times the
nominal link's smallest one, raised until they hold, minimised by L-BFGS (scipy) with JAX
gradients.

``write_mjcf`` writes that robot as MJCF with full float64 precision: one body per link
(pose, joint axis and anchor, range, damping, frictionloss, armature, actuatorfrcrange, the
lumped inertial), the EE body, gravity and the jaxwaiter limit numerics. Loading the file gives
the same ``Robot`` (standard parameters equal to round-off), so the identified torques are
reproduced; ``check_model_file`` measures this.
"""

from __future__ import annotations

import datetime
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize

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
    """A physically consistent standard parameter set that reproduces identified base parameters."""

    p: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[P] standard parameters (``regressor`` ordering)."""
    consistent: bool = static_field(default=False)
    """True when every link's pseudo-inertia is positive definite and fv, fc, ia >= 0."""
    min_eig: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[n] smallest pseudo-inertia eigenvalue of each link (> 0: physical)."""
    base_error: float = static_field(default=np.nan)
    """max |K p - p_b| (round-off: the constraint is kept exactly)."""
    distance: float = static_field(default=np.nan)
    """|| (p - p_nom) / s || (dimensionless)."""
    mode: str = static_field(default="exact")
    """'exact' (K p = p_b to round-off) or 'within uncertainty' (the relaxed fit)."""
    chi2: float = static_field(default=np.nan)
    """(K p - p_b)^T information (K p - p_b): 0 when exact; about r or less: within the data's noise."""


def consistent_parameters(
    robot: Robot, base: BaseParameters, values, information=None, margin: float = 1e-3, prior: float = 1e-2
) -> ConsistentParameters:
    """The standard parameters closest to ``robot``'s own that give base parameters ``values``
    [r] and are physically consistent (see the module docstring).

    First K p = values is imposed exactly. Noisy estimates of poorly excited combinations often
    admit no physical p; then, with ``information`` [r, r] (the estimate's inverse covariance),
    the fit is relaxed to minimise 1/2 (K p - values)^T information (K p - values) +
    prior/2 || (p - p_nom) / s ||^2 under the same conditions: the consistent model that is most
    likely given the data, ``chi2`` = (K p - values)^T information (K p - values) reports the
    price (about r or less: compatible with the data)."""
    n = robot.n_joints
    p_nom = np.asarray(standard_parameters(robot), float)
    s = np.maximum(np.abs(p_nom), np.tile(_FLOORS, n))
    K = base.K
    values = np.asarray(values, float)
    KS = K * s[None, :]
    rhs = values - K @ p_nom
    y0 = np.linalg.lstsq(KS, rhs, rcond=None)[0]
    _, sv, vt = np.linalg.svd(KS)
    rank = int(np.sum(sv > 1e-10 * sv[0]))
    N = vt[rank:].T  # [P, P - rank]
    J_nom = np.asarray(pseudo_inertia(p_nom, n))
    eig_nom = np.linalg.eigvalsh(J_nom)
    tr_nom = np.maximum(np.trace(J_nom, axis1=1, axis2=2), 1e-12)
    delta = np.where(eig_nom[:, 0] > 0, margin * eig_nom[:, 0], 1e-9 * tr_nom)
    nonneg = np.zeros((n, N_PER_JOINT), bool)
    nonneg[:, 10:] = True
    nonneg = nonneg.reshape(-1)
    p_nom_j, s_j, y0_j, N_j, K_j = (jnp.asarray(x) for x in (p_nom, s, y0, N, K))
    delta_j, tr_j, nn_j, v_j = jnp.asarray(delta), jnp.asarray(tr_nom), jnp.asarray(nonneg), jnp.asarray(values)

    def violation_p(p):
        lam = jnp.linalg.eigvalsh(pseudo_inertia(p, n))
        v_eig = jnp.sum(jax.nn.relu((delta_j[:, None] - lam) / tr_j[:, None]) ** 2)
        return v_eig + jnp.sum(jnp.where(nn_j, jax.nn.relu(-p / s_j), 0.0) ** 2)

    def solve(objective, p_of, x0):
        f = jax.jit(jax.value_and_grad(lambda x, w: objective(x) + w * violation_p(p_of(x))))
        x = x0
        for w in (1e2, 1e4, 1e6, 1e8, 1e10, 1e12):

            def fun(x, w=w):
                v, g = f(jnp.asarray(x), w)
                return float(v), np.asarray(g, float)

            x = scipy.optimize.minimize(fun, x, jac=True, method="L-BFGS-B", options={"maxiter": 3000}).x
            if float(violation_p(p_of(jnp.asarray(x)))) == 0.0:
                break
        return np.asarray(p_of(jnp.asarray(x)))

    def p_exact(z):  # the affine solution set of K p = values
        return p_nom_j + s_j * (y0_j + N_j @ z)

    p = solve(lambda z: 0.5 * jnp.sum((y0_j + N_j @ z) ** 2), p_exact, np.zeros(N.shape[1]))
    mode = "exact"
    if not _is_consistent(p, n, nonneg) and information is not None:
        info_j = jnp.asarray(information)

        def p_relaxed(y):  # any p near the nominal one
            return p_nom_j + s_j * y

        def objective(y):
            e = K_j @ p_relaxed(y) - v_j
            return 0.5 * e @ info_j @ e + 0.5 * prior * jnp.sum(y**2)

        p = solve(objective, p_relaxed, (p - p_nom) / s)
        mode = "within uncertainty"
    lam = np.linalg.eigvalsh(np.asarray(pseudo_inertia(p, n)))[:, 0]
    e = K @ p - values
    return ConsistentParameters(
        p=p, consistent=_is_consistent(p, n, nonneg), min_eig=lam, base_error=float(np.max(np.abs(e))),
        distance=float(np.linalg.norm((p - p_nom) / s)), mode=mode,
        chi2=float(e @ information @ e) if information is not None else np.nan,
    )


def _is_consistent(p, n, nonneg) -> bool:
    lam = np.linalg.eigvalsh(np.asarray(pseudo_inertia(p, n)))[:, 0]
    return bool(np.all(lam > 0) and np.all(np.asarray(p)[nonneg] >= 0))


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
