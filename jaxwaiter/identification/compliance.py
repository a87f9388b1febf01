"""Joint stiffness and damping from measured motor and link angles (Spong's flexible joint,
``dynamics.compliance``).

Notation: S samples, n joints; theta the motor angle (motor encoder through the gear, link
units), q the link angle (link-side encoder, or from an IMU), delta = theta - q the deflection.

The links obey M(q) q'' + h(q, q') = K delta + D delta', the left side the link-side torque
tau_link of the rigid arm with its payload (``newton_euler.rnea_with_cups``: the arm's links,
the tray and the cups rigidly attached, no friction or armature: those act on the motor side).
With a known or identified link model, every joint j gives S linear equations in its two
numbers,

    tau_link,j(t_s) = K_j delta_j(t_s) + D_j delta_j'(t_s),       s = 1..S,

solved by least squares joint by joint; the residual variance gives the standard deviations
sigma^2 (A_j^T A_j)^-1, and the condition number of the column-scaled A_j = [delta_j, delta_j']
says how separable the spring and the damper are on the data.

Derivatives: theta and q pass the zero-phase Butterworth low-pass of the rigid identification
(``estimate.filtered_derivatives``; its cutoff must lie above the arm's natural frequencies, or
the oscillation that carries delta' is filtered away) and central differences; the filter's
edges are dropped.

What the data resolve: K from the deflection under the gravity and inertia torques, to the
ratio of encoder noise to deflection (a deflection of mrad against encoder noise of urad: K to
a fraction of a percent); D only from the deflection rate, whose torque D delta' is a few percent
of the spring's below resonance (about 2 zeta omega / omega_n of it, zeta the damping ratio),
and from the link's decaying oscillations: D to some ten percent.

Validation (``predict_link_motion``): the link motion of a held-out recording is simulated from
its motor angles with the estimated K, D (RK4 on the sample grid, link dynamics of
``dynamics.compliance``), and its deflection compared with the measured one.

``simulate_flexible`` makes data: C MuJoCo's flexible arm (``verification.compliant``, the
links driven through the spring-dampers by the motor motion) along a rest-to-rest Fourier
excitation, encoder noise added.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._pytree import pytree_dataclass, static_field
from ..errors import field_error
from .estimate import filtered_derivatives
from .excitation import FourierTrajectory, _null_basis, _scale_into_limits, limit_use
from .regressor import map_states

MIN_SAMPLES = 100
"""Fewest samples of a recording: the filter's edges are dropped, and two numbers per joint
need many more equations than two to average the encoder noise."""


@pytree_dataclass
class FlexRecording:
    """Measured motor and link angles of one motion (numpy, [S, n])."""

    time: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[S] sample times (s), uniform."""
    theta: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[S, n] motor angles on the link side of the gear (rad)."""
    q: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[S, n] link angles (rad)."""


@pytree_dataclass
class JointCompliance:
    """Estimated stiffness and damping per joint with their uncertainty (numpy, [n])."""

    stiffness: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[n] K (N m/rad)."""
    damping: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[n] D (N m s/rad)."""
    stiffness_std: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[n] standard deviation of K (N m/rad)."""
    damping_std: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[n] standard deviation of D (N m s/rad)."""
    cond: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[n] condition number of each joint's column-scaled [delta, delta'] matrix."""
    residual_rms: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[n] RMS of tau_link - K delta - D delta' (N m)."""
    deflection_rms: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[n] RMS of the filtered deflection about its mean (rad): how much the data excite each spring."""
    n_samples: int = static_field(default=0)
    """Samples used (after the filter's edges are dropped)."""
    cutoff_hz: float = static_field(default=np.nan)
    """Low-pass cutoff used for the derivatives (Hz)."""

    def table(self, residual_acc_max: float) -> dict:
        """The scenario's ``[compliance]`` table of the estimate (``scenario.compliance``)."""
        return {"stiffness": self.stiffness.tolist(), "damping": np.maximum(self.damping, 0.0).tolist(),
                "residual_acc_max": float(residual_acc_max)}


def _check_recording(rec: FlexRecording, n: int, name: str) -> None:
    t = np.asarray(rec.time, float)
    if t.ndim != 1:
        raise field_error(f"{name}.time", f"shape {t.shape}", "a 1-D array of sample times (s)")
    S = t.size
    if S < MIN_SAMPLES:
        raise field_error(f"{name}.time", f"{S} samples", f"at least {MIN_SAMPLES} samples (uniform, s)")
    for field in ("theta", "q"):
        x = np.asarray(getattr(rec, field), float)
        if x.shape != (S, n):
            raise field_error(f"{name}.{field}", f"shape {x.shape}", f"shape ({S}, {n}): one column per joint, one row per sample time")
        bad = np.argwhere(~np.isfinite(x))
        if bad.size:
            i, j = bad[0]
            raise field_error(f"{name}.{field}[{i}, {j}]", float(x[i, j]), "a finite angle (rad)")


def _link_torques(robot, cups, q, qd, qdd):
    from ..dynamics.newton_euler import rnea_with_cups

    return jax.vmap(lambda a, b, c: rnea_with_cups(robot, cups, a, b, c)[0])(q, qd, qdd)


@functools.cache
def _program(name: str):
    """The compiled program ``name`` (``_xla.jit``: jaxwaiter's CPU compiler options; built on
    first use, cached by the robot's structure)."""
    from .._xla import jit

    return jit({"torques": _link_torques, "simulate": _simulate}[name])


def link_torques(robot, cups, q, qd, qdd) -> np.ndarray:
    """[S, n] link-side torques M(q) q'' + h(q, q') of the arm with the cups rigidly on the tray."""
    run = _program("torques")
    return map_states(lambda r, a, b, c: run(r, cups, a, b, c), robot, q, qd, qdd)


def _filtered(rec: FlexRecording, cutoff_hz: float):
    """(theta, theta', q, q', q'') [S', n] filtered, the edges dropped."""
    n = np.shape(rec.q)[1]
    both = np.concatenate([np.asarray(rec.q, float), np.asarray(rec.theta, float)], axis=1)
    d = filtered_derivatives(rec.time, both, np.zeros_like(both), cutoff_hz=cutoff_hz)
    return d.time, d.q[:, n:], d.qd[:, n:], d.q[:, :n], d.qd[:, :n], d.qdd[:, :n]


def identify_compliance(robot, cups, rec: FlexRecording, *, cutoff_hz: float = 40.0) -> JointCompliance:
    """Least-squares K, D per joint from a recording (see the module docstring); ``robot``,
    ``cups``: the link model (``cups`` None: none on the tray)."""
    n = robot.n_joints
    _check_recording(rec, n, "recording")
    _, th, thd, q, qd, qdd = _filtered(rec, cutoff_hz)
    tau = link_torques(robot, cups, q, qd, qdd)
    delta, delta_d = th - q, thd - qd
    S = q.shape[0]
    out = {k: np.zeros(n) for k in ("K", "D", "sK", "sD", "cond", "rms", "drms")}
    for j in range(n):
        A = np.stack([delta[:, j], delta_d[:, j]], axis=1)
        scale = np.linalg.norm(A, axis=0)
        if np.any(scale == 0):
            raise field_error(f"recording.q[:, {j}]", "no deflection", f"a motion that deflects joint {robot.joint_names[j]} (theta - q varying)")
        x, *_ = np.linalg.lstsq(A, tau[:, j], rcond=None)
        res = tau[:, j] - A @ x
        var = float(res @ res) / max(S - 2, 1)
        cov = var * np.linalg.inv(A.T @ A)
        out["K"][j], out["D"][j] = x
        out["sK"][j], out["sD"][j] = np.sqrt(np.diag(cov))
        out["cond"][j] = np.linalg.cond(A / scale)
        out["rms"][j] = np.sqrt(np.mean(res**2))
        out["drms"][j] = np.std(delta[:, j])
    return JointCompliance(stiffness=out["K"], damping=out["D"], stiffness_std=out["sK"], damping_std=out["sD"],
                           cond=out["cond"], residual_rms=out["rms"], deflection_rms=out["drms"], n_samples=S,
                           cutoff_hz=float(cutoff_hz))


def _simulate(robot, cups, y0, th, thd, h, K, D):
    """[S, 2n] link states (q, q') by RK4 on the sample grid, the motor state (th, thd) [S, n]
    linear between samples; the mass matrix held over each step (at its start)."""
    from ..dynamics.compliance import mass_matrix, spring_driven_acceleration

    n = th.shape[1]

    def f(y, a, ad, mass):
        q, qd = y[:n], y[n:]
        return jnp.concatenate([qd, spring_driven_acceleration(robot, cups, K, D, q, qd, a - q, ad - qd, mass)])

    def one(y, k):
        mass = mass_matrix(robot, cups, y[:n])
        a, b = (th[k], thd[k]), (th[k + 1], thd[k + 1])
        m = (0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]))
        k1 = f(y, *a, mass)
        k2 = f(y + 0.5 * h * k1, *m, mass)
        k3 = f(y + 0.5 * h * k2, *m, mass)
        k4 = f(y + h * k3, *b, mass)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return y, y

    _, ys = jax.lax.scan(one, y0, jnp.arange(th.shape[0] - 1))
    return jnp.concatenate([y0[None], ys])


def predict_link_motion(robot, cups, stiffness, damping, rec: FlexRecording, *, cutoff_hz: float = 40.0):
    """(time [S'], q_link [S', n]) the link motion the spring-dampers K, D make of the recording's
    (filtered) motor motion, from its measured link state at the first kept sample."""
    n = robot.n_joints
    _check_recording(rec, n, "recording")
    t, th, thd, q, qd, _ = _filtered(rec, cutoff_hz)
    h = float(np.mean(np.diff(t)))
    f = lambda x: jnp.asarray(np.asarray(x, float))
    ys = _program("simulate")(robot, cups, f(np.concatenate([q[0], qd[0]])), f(th), f(thd), f(h), f(stiffness), f(damping))
    return t, np.asarray(ys)[:, :n]


def validate_compliance(robot, cups, est: JointCompliance, rec: FlexRecording) -> dict[str, Any]:
    """Deflection prediction on a recording not fitted: per joint the RMS of the predicted minus
    the measured (filtered) deflection, and that RMS relative to the measured deflection's RMS
    about its mean."""
    t, th, _, q, _, _ = _filtered(rec, est.cutoff_hz)
    _, q_pred = predict_link_motion(robot, cups, est.stiffness, np.maximum(est.damping, 0.0), rec, cutoff_hz=est.cutoff_hz)
    measured, predicted = th - q, th - q_pred
    err = np.sqrt(np.mean((predicted - measured) ** 2, axis=0))
    swing = np.std(measured, axis=0)
    return {"time": t, "deflection_measured": measured, "deflection_predicted": predicted,
            "rms_error": err, "relative_error": err / np.maximum(swing, 1e-300)}


def excitation(robot, *, q_center, period: float = 4.0, harmonics: int = 8, limit_fraction: float = 0.6,
               seed: int = 0) -> FourierTrajectory:
    """A random rest-to-rest Fourier motion about ``q_center`` [n] (``excitation.FourierTrajectory``),
    its amplitudes scaled until the largest use of any limit (position, speed, acceleration,
    jerk, nominal torque) is ``limit_fraction``."""
    if not 0 < limit_fraction <= 1:
        raise field_error("limit_fraction", limit_fraction, "a fraction in (0, 1] of the limits")
    n, L = robot.n_joints, harmonics
    q_center = np.asarray(q_center, float)
    if q_center.shape != (n,):
        raise field_error("q_center", q_center.tolist(), f"{n} joint positions (rad)")
    na, nb = _null_basis(np.ones(L)), _null_basis(np.arange(1, L + 1, dtype=float))
    rng = np.random.default_rng(seed)
    lim = robot.limits()
    vmax = np.where(np.isfinite(lim["qd_max"]), lim["qd_max"], 2.0)

    def unpack(z):
        return FourierTrajectory(a=z["a"] @ na.T, b=z["b"] @ nb.T, q0=z["q0"], period=float(period))

    n_check = 20 * L
    rest = max(limit_use(robot, unpack({"a": np.zeros((n, L - 1)), "b": np.zeros((n, L - 1)), "q0": q_center}), n_check).values())
    if rest >= limit_fraction:
        raise field_error("limit_fraction", limit_fraction, f"a fraction above {rest:.3g}, the limit use at rest at q_center (gravity torques, position)")
    z = {"a": rng.normal(size=(n, L - 1)) * vmax[:, None], "b": rng.normal(size=(n, L - 1)) * vmax[:, None], "q0": q_center}
    z, _ = _scale_into_limits(robot, unpack, z, n_check, safety=limit_fraction)
    tr = unpack(z)
    return FourierTrajectory(a=np.asarray(tr.a), b=np.asarray(tr.b), q0=np.asarray(tr.q0), period=float(period))


def simulate_flexible(scenario, compliance, trajectory: FourierTrajectory, *, rate_hz: float = 1000.0,
                      timestep: float = 5e-4, theta_noise: float = 0.0, q_noise: float = 0.0, settle: float = 0.5,
                      seed: int = 0) -> FlexRecording:
    """One period of ``trajectory`` played by the motors of C MuJoCo's flexible arm
    (``verification.compliant.compliant_arm_model``: the scenario's arm with its cups rigidly
    on the tray, spring-dampers K, D), sampled at ``rate_hz`` with Gaussian encoder noise
    (standard deviations ``theta_noise``, ``q_noise``, rad). The arm first settles ``settle`` s
    at the trajectory's start (it starts at its static sag).

    MuJoCo integrates by RK4 (error of the deflection rate below 0.3 % of D's torque at 0.5 ms):
    its first-order integrators at 0.25 ms shift the link's oscillation by as much as the damper's
    own torque (an apparent D several times the true one, of opposite sign), so they would test
    the integrator, not the estimate."""
    import mujoco

    from ..dynamics.compliance import static_deflection
    from ..verification.compliant import compliant_arm_model

    every = round(1.0 / (rate_hz * timestep))
    if every < 1 or abs(every * rate_hz * timestep - 1.0) > 1e-9:
        raise field_error("rate_hz", rate_hz, f"a rate whose period is a whole number of MuJoCo steps of {timestep:g} s")
    model, qadr, _ = compliant_arm_model(scenario, compliance, timestep)
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4  # see the docstring
    data = mujoco.MjData(model)
    n_settle = round(settle / timestep)
    n_play = round(trajectory.period / timestep)
    t_mid = (np.arange(n_play) + 0.5) * timestep
    qm, qdm, _, _ = (np.asarray(x) for x in trajectory.sample(t_mid))
    start = np.asarray(trajectory.sample(np.zeros(1))[0])[0]
    data.qpos[qadr] = start - static_deflection(scenario.robot, scenario.cups, compliance.stiffness, start)
    data.ctrl[0::2], data.ctrl[1::2] = start, 0.0
    for _ in range(n_settle):
        mujoco.mj_step(model, data)
    S = n_play // every + 1
    q = np.zeros((S, len(qadr)))
    for k in range(n_play):
        if k % every == 0:
            q[k // every] = data.qpos[qadr]
        data.ctrl[0::2] = qm[k]
        data.ctrl[1::2] = qdm[k]
        mujoco.mj_step(model, data)
    q[-1] = data.qpos[qadr]
    t = np.arange(S) / rate_hz
    theta = np.asarray(trajectory.sample(t)[0])
    rng = np.random.default_rng(seed)
    return FlexRecording(time=t, theta=theta + theta_noise * rng.standard_normal(theta.shape),
                         q=q + q_noise * rng.standard_normal(q.shape))


def write_recording(path: str, joint_names, rec: FlexRecording) -> str:
    """Write a recording as CSV: time, theta_<joint>, q_<joint> (s, rad)."""
    import csv
    import os

    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    head = ["time"] + [f"theta_{j}" for j in joint_names] + [f"q_{j}" for j in joint_names]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(head)
        for row in np.concatenate([np.asarray(rec.time)[:, None], rec.theta, rec.q], axis=1):
            w.writerow([f"{x:.12g}" for x in row])
    return path


def read_recording(path: str, joint_names) -> FlexRecording:
    """Read a CSV with the columns time (s), theta_<joint> and q_<joint> (rad) of every joint
    (any order, extra columns ignored)."""
    import csv
    import os

    from .data import DataError

    need = ["time"] + [f"theta_{j}" for j in joint_names] + [f"q_{j}" for j in joint_names]
    if not os.path.isfile(path):
        raise field_error("data file", path, f"an existing CSV file with columns {need}", DataError)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh, strict=True)
            rows = [r for r in reader if r and any(x.strip() for x in r)]
    except UnicodeDecodeError as exc:
        raise DataError(f"data file {path}: not a UTF-8 text (CSV) file: {exc}") from None
    except csv.Error as exc:
        raise DataError(f"data file {path}: line {reader.line_num}: not valid CSV: {exc}") from None
    header = [h.strip() for h in rows[0]] if rows else []
    missing = [c for c in need if c not in header]
    if missing:
        raise field_error(f"columns of {path!r}", missing, f"present: the file needs {need}; it has {header}", DataError)
    idx = [header.index(c) for c in need]
    out = np.zeros((len(rows) - 1, len(need)))
    for i, r in enumerate(rows[1:]):
        for k, c in enumerate(idx):
            try:
                out[i, k] = float(r[c]) if c < len(r) else np.nan
            except ValueError:
                raise field_error(f"{need[k]} in row {i + 2} of {path!r}", r[c], "a number", DataError) from None
    n = len(joint_names)
    return FlexRecording(time=out[:, 0], theta=out[:, 1 : 1 + n], q=out[:, 1 + n :])


def _per_joint(names, x) -> dict:
    return dict(zip(names, np.asarray(x, float).tolist()))


def identify_compliance_file(data_path: str, scenario, out_path: str, *, cutoff_hz: float = 40.0,
                             validate: str | None = None, residual_acc_max: float | None = None) -> dict[str, Any]:
    """K, D of ``scenario``'s arm (its robot and cups as the link model) from the recording CSV
    ``data_path``; writes ``out_path``, a ``[compliance]`` table ready for a scenario, and
    ``<out_path without extension>.json`` (report). ``validate``: a second recording, not fitted,
    whose deflection the estimate predicts. ``residual_acc_max`` of the table: the scenario's
    (when it has a ``[compliance]`` table) or 0.5 m/s^2."""
    import json
    import os

    names = scenario.robot.joint_names
    rec = read_recording(data_path, names)
    held = read_recording(validate, names) if validate is not None else None  # bad input before the work
    _check_recording(rec, len(names), f"recording {data_path!r}")
    if held is not None:
        _check_recording(held, len(names), f"recording {validate!r}")
    est = identify_compliance(scenario.robot, scenario.cups, rec, cutoff_hz=cutoff_hz)
    if residual_acc_max is None:
        residual_acc_max = float(scenario.compliance.residual_acc_max) if scenario.compliance is not None else 0.5
    table = est.table(residual_acc_max)
    report: dict[str, Any] = {
        "data": os.path.abspath(data_path), "n_samples": est.n_samples, "cutoff_hz": est.cutoff_hz,
        "stiffness": _per_joint(names, est.stiffness), "stiffness_std": _per_joint(names, est.stiffness_std),
        "damping": _per_joint(names, est.damping), "damping_std": _per_joint(names, est.damping_std),
        "cond": _per_joint(names, est.cond), "residual_rms": _per_joint(names, est.residual_rms),
        "deflection_rms": _per_joint(names, est.deflection_rms), "compliance": table,
    }
    if held is not None:
        v = validate_compliance(scenario.robot, scenario.cups, est, held)
        report["validation"] = {"source": os.path.abspath(validate), "deflection_rms_error": _per_joint(names, v["rms_error"]),
                                "deflection_relative_error": _per_joint(names, v["relative_error"])}
    os.makedirs(os.path.dirname(os.path.abspath(out_path)), exist_ok=True)
    with open(out_path, "w") as fh:
        fh.write(f"# joint stiffness and damping identified from {os.path.basename(data_path)} "
                 f"({est.n_samples} samples, low-pass {est.cutoff_hz:g} Hz)\n[compliance]\n")
        fh.write(f"stiffness = [{', '.join(f'{x:.6g}' for x in table['stiffness'])}]   # N m/rad\n")
        fh.write(f"damping = [{', '.join(f'{x:.6g}' for x in table['damping'])}]   # N m s/rad\n")
        fh.write(f"residual_acc_max = {table['residual_acc_max']:g}   # m/s^2\n")
    report_path = os.path.splitext(out_path)[0] + ".json"
    with open(report_path, "w") as fh:
        json.dump(report, fh, indent=1)
    return {**report, "table_file": out_path, "report_file": report_path, "estimate": est}


def simulate_compliance_file(out_csv: str, scenario, *, period: float = 6.0, harmonics: int = 10,
                             limit_fraction: float = 0.8, rate_hz: float = 1000.0, theta_noise: float = 1e-6,
                             q_noise: float = 5e-6, seed: int = 0) -> dict[str, Any]:
    """Write a recording of ``scenario``'s flexible arm (its ``[compliance]`` table the true K, D)
    along a random excitation about its start q0 (``simulate_flexible``). Returns a summary."""
    if scenario.compliance is None:
        raise field_error("compliance", None, "a [compliance] table in the scenario: the true stiffness and damping to simulate")
    tr = excitation(scenario.robot, q_center=np.asarray(scenario.q0), period=period, harmonics=harmonics,
                    limit_fraction=limit_fraction, seed=seed)
    rec = simulate_flexible(scenario, scenario.compliance, tr, rate_hz=rate_hz, theta_noise=theta_noise,
                            q_noise=q_noise, seed=seed + 1)
    write_recording(out_csv, scenario.robot.joint_names, rec)
    return {"csv": out_csv, "samples": int(rec.time.size), "stiffness": np.asarray(scenario.compliance.stiffness).tolist(),
            "damping": np.asarray(scenario.compliance.damping).tolist()}
