"""``verify``: replay a solved trajectory in MuJoCo with free cups and measure what they do.

Shapes (B cases, k cups, S recorded samples, W wrench samples): metrics [B, k]; time series
[B, S, k]; wrenches [W, k, 6] (force, moment of the tray on the cup at the footprint centre,
tray frame E) for one case.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._pytree import pytree_dataclass, static_field
from ..errors import field_error
from . import metrics as _metrics
from . import replay as _replay
from .replay import Cases
from .scene import ContactParams, build_scene
from .sweep import Sweep, sweep_cases


@pytree_dataclass
class Verification:
    """What the cups did in simulation, per case and cup (see ``verify``)."""

    cases: Cases
    """The simulated cases (friction, masses, positions, time scaling) [B, ...]."""
    slip_mm: Any
    """[B, k] largest distance the footprint centre moved on the tray (mm)."""
    tilt_deg: Any
    """[B, k] largest tilt of the cup axis from the tray normal (deg)."""
    lift_mm: Any
    """[B, k] largest rise of the lowest footprint point above its rest height (mm)."""
    twist_deg: Any
    """[B, k] largest rotation about the tray normal relative to the tray (deg)."""
    fallen: Any
    """[B, k] at the end tipped past atan(r0 / h_c) or off the tray."""
    time: Any
    """[S] sample times from the start of the trajectory (s)."""
    slip_t_mm: Any
    """[B, S, k] slip along the run (mm)."""
    wrench_time: Any
    """[W] times of the wrench samples from the start of the trajectory (s)."""
    wrench_sim: Any
    """[W, k, 6] MuJoCo's contact force and moment on each cup (mj_contactForce summed), at P, frame E."""
    wrench_model: Any
    """[W, k, 6] jaxwaiter's model wrench at the same times."""
    force_rms: Any
    """[k] RMS over W of |f_sim - f_model| / (m g)."""
    moment_rms: Any
    """[k] RMS over W of |M_sim - M_model| / (m g r0)."""
    wrench_case: int = static_field(default=0)
    """Index of the case the wrenches belong to (the one whose cups slipped least)."""
    backend: str = static_field(default="cpu")
    """'cpu' (C MuJoCo, mujoco.rollout) or 'mjx'."""
    cup_names: tuple = static_field(default=())
    """Cup names."""
    axes: tuple = static_field(default=())
    """((axis, values), ...) of the sweep; cases are their product, the last axis fastest."""
    t_e: float = static_field(default=0.0)
    """Duration of the unscaled trajectory (s)."""

    def to_dict(self) -> dict:
        """JSON-ready summary: per-case metrics, the sweep axes and the wrench comparison."""
        c = self.cases
        cases = []
        for b in range(c.n_cases):
            cases.append({
                "mu": np.asarray(c.mu[b]).tolist(), "mass": np.asarray(c.mass[b]).tolist(),
                "position": np.asarray(c.position[b]).tolist(), "scale": float(c.scale[b]),
                **{key: np.asarray(getattr(self, key)[b]).tolist() for key in ("slip_mm", "tilt_deg", "lift_mm", "twist_deg", "fallen")},
            })
        return {
            "backend": self.backend, "cup_names": list(self.cup_names), "t_e": self.t_e,
            "axes": {a: list(v) for a, v in self.axes}, "cases": cases,
            "wrench": {
                "case": self.wrench_case, "force_rms_over_mg": np.asarray(self.force_rms).tolist(),
                "moment_rms_over_mg_r0": np.asarray(self.moment_rms).tolist(),
            },
        }


def verify(
    scenario,
    solution,
    *,
    backend: str = "cpu",
    sweep: Sweep | None = None,
    params: ContactParams | None = None,
    settle: float = 0.2,
    tail: float = 0.5,
    record_every: int = 1,
    wrench_every: int = 10,
    nthread: int | None = None,
) -> Verification:
    """Replay ``solution`` with free cups in MuJoCo and measure slip, tilt, lift, twist.

    Args:
      scenario, solution: what ``jaxwaiter.solve`` took and returned (or ``io.read_solution``).
      backend: 'cpu' (C MuJoCo, ``mujoco.rollout`` over threads) or 'mjx' (jit + vmap).
      sweep: a ``Sweep``; its Cartesian product is simulated as one batch. None: the nominal case.
      params: contact and simulation parameters (``ContactParams``).
      settle, tail: rest before the trajectory and after its end (s).
      record_every: keep every n-th step for the metrics (MJX: less memory).
      wrench_every: steps between the samples of the contact-wrench comparison.
      nthread: threads of the CPU rollout (default: all cores).
    """
    if backend not in ("cpu", "mjx"):
        raise field_error("backend", backend, "'cpu' (C MuJoCo) or 'mjx'")
    params = params or ContactParams()
    scene = build_scene(scenario, params)
    dt = params.timestep
    if abs(settle / dt - round(settle / dt)) > 1e-9 or round(settle / dt) % record_every:
        raise field_error("settle", settle, f"a multiple of timestep * record_every = {dt * record_every} s")
    traj = _replay.trajectory_from_solution(solution)
    cases = sweep_cases(scenario, sweep)
    B = cases.n_cases
    T = _replay.n_steps(traj, cases, dt, settle, tail)
    T += (-T) % record_every
    wrenches = np.stack([_replay.case_controls(scene, scenario, traj, cases, b, T, settle) for b in range(B)])
    ctrl = _replay.xfrc_controls(scene, wrenches)
    fields = _replay.case_model_fields(scene, scenario, cases)
    qpos0 = _replay.initial_qpos(scene, scenario, cases)
    if backend == "cpu":
        from . import cpu

        qpos_all, qvel_all = cpu.rollout(scene.model, fields, qpos0, ctrl, nthread=nthread)
        qpos = qpos_all[:, ::record_every]
    else:
        from . import mjx

        qpos = mjx.rollout(scene.model, fields, qpos0, ctrl, record_every=record_every)
        qpos_all = qvel_all = None
    ref = round(settle / dt) // record_every
    motion = _metrics.cup_motion(scene, scenario, qpos, ref)
    summary = _metrics.summarize(scenario, motion, ref, cases.position)
    wb = int(np.argmin(np.max(summary["slip_mm"], axis=1)))  # the case whose cups moved least
    w_sim, w_model, w_t, f_rms, m_rms = _wrench_comparison(
        scene, scenario, traj, cases, fields, ctrl, wb, qpos_all, qvel_all, settle, wrench_every, T
    )
    time = (np.arange(qpos.shape[1]) * record_every * dt - settle)[ref:]
    return Verification(
        cases=cases, **summary, time=time, slip_t_mm=1e3 * motion["slip"][:, ref:], wrench_time=w_t,
        wrench_sim=w_sim, wrench_model=w_model, force_rms=f_rms, moment_rms=m_rms, wrench_case=wb,
        backend=backend, cup_names=tuple(scenario.cup_names), axes=sweep.axes() if sweep is not None else (),
        t_e=float(np.asarray(traj.time)[-1]),
    )


def _wrench_comparison(scene, scenario, traj, cases, fields, ctrl, b, qpos_all, qvel_all, settle, every, T):
    """MuJoCo's contact wrench (C MuJoCo, re-evaluated at the simulated states of case b) next to
    the model's along the trajectory. For the MJX backend case b is re-run in C MuJoCo first."""
    import jax
    import jax.numpy as jnp

    from ..model.cup import Cup
    from . import cpu

    dt = scene.params.timestep
    if qpos_all is None:
        one = {key: v[b : b + 1] for key, v in fields.items()}
        q0 = _replay.initial_qpos(scene, scenario, cases)[b : b + 1]
        qp, qv = cpu.rollout(scene.model, one, q0, ctrl[b : b + 1], nthread=1)
        qp, qv = qp[0], qv[0]
    else:
        qp, qv = qpos_all[b], qvel_all[b]
    idx = np.arange(round(settle / dt), T, every)
    w_sim = cpu.contact_wrench(scene.model, fields, scene, qp[idx], qv[idx], ctrl[b, idx], b)
    scale = float(np.asarray(cases.scale)[b])
    ref = jax.vmap(lambda t: _replay.reference(traj, scale, t, settle))(jnp.asarray(idx * dt))
    cups: Cup = _replay.case_cups(scenario, jax.tree_util.tree_map(jnp.asarray, cases), b)
    w_model = _metrics.model_wrench(scenario.robot, cups, *(np.asarray(x) for x in ref))
    f_rms, m_rms = _metrics.wrench_errors(w_sim, w_model, np.asarray(cups.mass), np.asarray(cups.footprint_radius))
    return w_sim, w_model, idx * dt - settle, f_rms, m_rms
