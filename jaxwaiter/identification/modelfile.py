"""A model file of the identified robot that ``load_robot`` and a scenario's ``robot.file`` load.

Only base parameters are identifiable; the solver needs a full, physically consistent robot.
``consistent_parameters`` picks the consistent standard parameter vector p that the data make
most likely, with a weak pull towards the nominal model for what the data do not determine:

    minimise  1/2 (K p - p_b)^T F (K p - p_b) + prior/2 || (p - p_nom) / s ||^2

with K the base map, p_b the estimate and F its information matrix (inverse covariance), s a
per-parameter scale (|p_nom| or a floor per kind). Consistency holds by construction: each
link's 4x4 pseudo-inertia J = [[tr(I_o)/2 1 - I_o, h], [h^T, m]] is written as L L^T with a
log-Cholesky factor L (positive definite, i.e. m > 0 and the inertia about the COM meets the
triangle inequalities strictly, what a body of positive density has and MuJoCo's compiler
requires; Rucker and Wensing 2022), and fv, fc, ia are softplus of free numbers. The problem
is then unconstrained; optax's L-BFGS solves it in one jit. chi2 = (K p - p_b)^T F (K p - p_b)
measures what consistency costs in the data's own units (about r or less: within the noise).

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
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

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
    mode: str = static_field(default="most likely consistent")
    """How p was chosen."""
    chi2: float = static_field(default=np.nan)
    """(K p - p_b)^T information (K p - p_b): about r or less: within the data's noise."""


def _tril_index():
    return np.tril_indices(4)


def _params_from_cholesky(x, n: int):
    """Standard parameters [P] from the unconstrained vector x [13 n]: per link a log-Cholesky
    factor L of the pseudo-inertia (J = L L^T, 10 numbers, diagonal exp(.)) and the softplus of
    fv, fc, ia; every x gives a physically consistent p."""
    rows, cols = _tril_index()
    xb = x.reshape(n, N_PER_JOINT)
    diag = rows == cols

    def one(v):
        vals = jnp.where(jnp.asarray(diag), jnp.exp(v[:10]), v[:10])
        L = jnp.zeros((4, 4)).at[rows, cols].set(vals)
        J = L @ L.T
        sig, h, m = J[:3, :3], J[:3, 3], J[3, 3]
        i_o = jnp.trace(sig) * jnp.eye(3) - sig
        six = jnp.stack([i_o[0, 0], i_o[0, 1], i_o[0, 2], i_o[1, 1], i_o[1, 2], i_o[2, 2]])
        return jnp.concatenate([m[None], h, six, jax.nn.softplus(v[10:])])

    return jax.vmap(one)(xb).reshape(-1)


def _cholesky_from_params(p, n: int) -> np.ndarray:
    """Inverse of ``_params_from_cholesky`` (pseudo-inertias lifted to positive definite)."""
    rows, cols = _tril_index()
    J = np.asarray(pseudo_inertia(p, n))
    b = np.asarray(p).reshape(n, N_PER_JOINT)
    out = np.zeros((n, N_PER_JOINT))
    for i in range(n):
        Ji = 0.5 * (J[i] + J[i].T)
        lam = np.linalg.eigvalsh(Ji)
        floor = 1e-6 * max(np.trace(Ji), 1e-6)
        if lam[0] < floor:
            Ji = Ji + (floor - lam[0]) * np.eye(4)
        L = np.linalg.cholesky(Ji)
        v = L[rows, cols]
        v[rows == cols] = np.log(v[rows == cols])
        f = np.maximum(b[i, 10:], 1e-6)
        out[i, :10], out[i, 10:] = v, f + np.log(-np.expm1(-f))  # softplus^-1
    return out.reshape(-1)


def consistent_parameters(
    robot: Robot, base: BaseParameters, values, information=None, prior: float = 1e-4, iterations: int = 2000
) -> ConsistentParameters:
    """The physically consistent standard parameters that best explain the identified base
    parameters ``values`` [r] (see the module docstring): minimise
    1/2 (K p - values)^T information (K p - values) + prior/2 || (p - p_nom) / s ||^2 over
    p = p(x) consistent by construction (``_params_from_cholesky``), by L-BFGS (optax, one jit).
    ``information`` [r, r] is the estimate's inverse covariance (default: values known to
    1e-6 relative). ``chi2`` reports the first term times 2: about r or less means the model
    file is compatible with the data."""
    n = robot.n_joints
    values = np.asarray(values, float)
    if information is None:
        information = np.diag(1.0 / (1e-6 * np.maximum(np.abs(values), 1e-6)) ** 2)
    p_nom = np.asarray(standard_parameters(robot), float)
    s = np.maximum(np.abs(p_nom), np.tile(_FLOORS, n))
    info = np.asarray(information, float)
    x0 = _cholesky_from_params(p_nom, n)
    x = _minimise(jnp.asarray(x0), jnp.asarray(base.K), jnp.asarray(values), jnp.asarray(info), jnp.asarray(p_nom),
                  jnp.asarray(s), float(prior), n, int(iterations))
    p = np.asarray(_params_from_cholesky(jnp.asarray(x), n))
    lam = np.linalg.eigvalsh(np.asarray(pseudo_inertia(p, n)))[:, 0]
    e = base.K @ p - values
    return ConsistentParameters(
        p=p, consistent=_is_consistent(p, n), min_eig=lam, base_error=float(np.max(np.abs(e))),
        distance=float(np.linalg.norm((p - p_nom) / s)), mode="most likely consistent", chi2=float(e @ info @ e),
    )


@partial(jax.jit, static_argnums=(7, 8))
def _minimise(x0, K, values, info, p_nom, s, prior, n, iterations):
    def f(x):
        p = _params_from_cholesky(x, n)
        e = K @ p - values
        return 0.5 * e @ info @ e / values.shape[0] + 0.5 * prior * jnp.sum(((p - p_nom) / s) ** 2) / values.shape[0]

    opt = optax.lbfgs()
    vg = optax.value_and_grad_from_state(f)

    def step(carry, _):
        x, state = carry
        value, grad = vg(x, state=state)
        upd, state = opt.update(grad, state, x, value=value, grad=grad, value_fn=f)
        return (optax.apply_updates(x, upd), state), value

    (x, _), _ = jax.lax.scan(step, (x0, opt.init(x0)), None, length=iterations)
    return x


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
