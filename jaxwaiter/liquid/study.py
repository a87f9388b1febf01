"""SPH study along a trajectory: every filling of one cup-frame motion in one vmap; spill,
spill time, landing points, the critical filling height bracket (paper Section 6)."""

from __future__ import annotations

import os
import time

import numpy as np


def save_motion(path: str, d: dict, t_e: float) -> None:
    """Write a cup-frame motion dict (``trajectory.cup_frame_motion``) and t_e to .npz."""
    np.savez(path, t_e=t_e, **d)


def parse_fill(text: str):
    """'a:b:n' (n values from a to b) or 'a,b,c' (m)."""
    if ":" in text:
        a, b, n = text.split(":")
        return list(np.linspace(float(a), float(b), int(n)))
    return [float(v) for v in text.split(",")]


def load_motion(motion_file, vibration=None):
    """(ContainerMotion, t_e) from a motion .npz (``save_motion``), with the optional vibration
    (Hz, m/s^2) superposed while t <= t_e."""
    from jaxwaiter.liquid import motion

    d = np.load(motion_file)
    dt_m = float(d["t"][1] - d["t"][0])
    t_e = float(d["t_e"]) if "t_e" in d else float(d["t"][-1])
    mo = motion.from_arrays(dt_m, d["rot"], d["pos"], d["vel"], d["acc"], d["omega"], d["alpha"], d["gravity"])
    if vibration is not None:
        mo = motion.with_vibration(mo, vibration[0], vibration[1], t_e)
    return mo, t_e


STUDY_PARAMS = {"c0": 12.0, "alpha": 0.1}
"""The study's SPH parameters besides dx (``sph.SPHParams``): speed of sound, artificial viscosity."""

RECORD_EVERY = 10
"""Steps per record of the study's runs."""


def case_size(motion_file, fills, dx, t_after):
    """(particles of the stacked fillings, time steps) of a case, without running it (host only)."""
    from jaxwaiter.liquid import geometry, sph

    d = np.load(motion_file)
    t_e = float(d["t_e"]) if "t_e" in d else float(d["t"][-1])
    par = sph.SPHParams(dx=dx, **STUDY_PARAMS)
    wall = geometry.cup_walls(geometry.PAPER_CUP, dx)
    nmax = max(len(geometry.cup_fluid(geometry.PAPER_CUP, float(h), dx)[0]) for h in fills)
    steps = int(np.ceil((t_e + t_after) / float(par.dt) / RECORD_EVERY)) * RECORD_EVERY
    return len(fills) * (nmax + len(wall)), steps


def _grow(res, grid) -> float:
    """Capacity factor for the next attempt after an overflow: x1.5, or more if the peak sizes
    the run needed (``Records.peak``) ask for more."""
    peak = np.asarray(res.records.peak).reshape(-1, 4).max(axis=0)
    cell = peak[2] / grid.max_per_cell
    # with a cell overflowed the list lengths are lower bounds: scale them by the cell's shortfall
    lists = max(peak[0] / grid.max_neighbors, peak[1] / grid.max_wall_neighbors) * max(1.0, cell)
    return max(1.5, 1.1 * float(max(cell, lists)))


def run_case(motion_file, fills, dx, vibration, t_after, dtype_name="float32", capacity=1.0, max_attempts=3,
             deadline=None):
    """SPH of the paper's cup filled to each of ``fills`` along the motion in ``motion_file``
    (optionally with a vibration (Hz, m/s^2)); returns a JSON-ready dict.

    All fillings run as one batch. A batch in which some filling's neighbour lists overflowed
    is run again with list and cell sizes grown by ``_grow`` (at least x1.5; shapes are static,
    so each attempt compiles anew), up to ``max_attempts`` runs or until ``deadline``
    (``time.perf_counter()`` value) would be passed; every attempt is listed in the result.
    Per filling, ``sound`` is True when its lists never overflowed, the skin held and no
    particle was lost (left the grid's box other than over the rim, e.g. through the wall)."""
    import jax
    import jax.numpy as jnp

    from jaxwaiter.liquid import geometry, sph, validation

    if max_attempts < 1:
        raise ValueError(f"max_attempts = {max_attempts} is invalid: >= 1")
    mo, t_e = load_motion(motion_file, vibration)
    cup = geometry.PAPER_CUP
    par = sph.SPHParams(dx=dx, **STUDY_PARAMS)
    dtype = jnp.float32 if dtype_name == "float32" else jnp.float64
    t_end = t_e + t_after
    nb = int(np.ceil(t_end / float(par.dt) / RECORD_EVERY))
    # the stacked fillings run as one batch; the neighbour lists are rebuilt whenever a particle
    # has moved half the skin (sph.simulate's adaptive rebuild), so no neighbour is ever missed
    f = jax.jit(sph.simulate, static_argnums=(3, 4, 5))
    attempts = []
    while True:
        stacked, counts = validation.stack_fillings(cup, fills, dx, par, dtype=dtype, capacity=capacity)
        g = stacked.grid
        t0 = time.perf_counter()
        res = jax.block_until_ready(f(par, stacked, mo, nb, RECORD_EVERY, None))
        wall = time.perf_counter() - t0
        over = np.asarray(res.records.overflow).reshape(len(fills), -1).any(axis=1)
        attempts.append({"capacity": capacity, "max_neighbors": g.max_neighbors,
                         "max_wall_neighbors": g.max_wall_neighbors, "max_per_cell": g.max_per_cell,
                         "peak": [int(v) for v in np.asarray(res.records.peak).reshape(-1, 4).max(axis=0)],
                         "overflow_fills": [float(h) for h, o in zip(fills, over) if o],
                         "n_rebuilds": int(np.max(np.asarray(res.n_rebuilds))), "wall_s_incl_compile": wall})
        if not over.any() or len(attempts) >= max_attempts:
            break
        if deadline is not None and time.perf_counter() + 1.5 * wall > deadline:
            attempts[-1]["retry_skipped"] = "time budget"
            break
        capacity = capacity * _grow(res, g)
    land = np.asarray(jax.vmap(sph.landing_points)(res.state))
    skin_ok = bool(np.all(np.asarray(res.skin_ok)))
    out = []
    for i, h in enumerate(fills):
        st_t = np.asarray(res.state.spill_time[i])
        sp = np.isfinite(st_t)
        n_lost = int(np.isfinite(np.asarray(res.state.lost_time[i])).sum())
        out.append({
            "fill": float(h), "n_fluid": int(counts[i]), "n_spilled": int(sp.sum()),
            "spilled_mass_fraction": float(sp.sum() / counts[i]),
            "first_spill_time": float(st_t[sp].min()) if sp.any() else None,
            "landing_mean": [float(v) for v in np.nanmean(land[i][sp], axis=0)] if sp.any() else None,
            "landing_std": [float(v) for v in np.nanstd(land[i][sp], axis=0)] if sp.any() else None,
            "z_wall_max": float(np.max(np.asarray(res.records.z_wall[i]))),
            "v_max": float(np.max(np.asarray(res.records.v_max[i]))),
            "overflow": bool(over[i]), "n_lost": n_lost,
            # a filling that missed neighbours (skin), dropped some (list sizes) or leaked is no result
            "sound": skin_ok and not bool(over[i]) and n_lost == 0,
        })
    steps = nb * RECORD_EVERY
    n_part = int(stacked.x0.shape[0] * stacked.x0.shape[1])
    wall_all = sum(a["wall_s_incl_compile"] for a in attempts)
    return {"motion": os.path.basename(motion_file), "t_e": t_e, "t_end": t_end, "dx": dx, "dt": float(res.dt[0]),
            "steps": steps, "particles_total": n_part, "wall_s_incl_compile": wall_all,
            "particle_steps_per_s": n_part * steps * len(attempts) / wall_all, "skin_ok": skin_ok,
            "n_rebuilds": attempts[-1]["n_rebuilds"], "attempts": attempts,
            "sound": all(f["sound"] for f in out), "vibration": vibration, "fills": out}


def h_crit(case, min_fraction=0.0):
    """Smallest filling that spills (more than min_fraction of its particles), and the
    largest below it that does not, among the sound fillings (``run_case``) only."""
    sound = [f for f in case["fills"] if f.get("sound", True)]
    spill = [f for f in sound if f["n_spilled"] > min_fraction * f["n_fluid"]]
    dry = [f for f in sound if f["n_spilled"] <= min_fraction * f["n_fluid"]]
    lo = max([f["fill"] for f in dry if not spill or f["fill"] < min(s["fill"] for s in spill)], default=None)
    return (lo, min([f["fill"] for f in spill], default=None))


