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


def run_case(motion_file, fills, dx, vibration, t_after, dtype_name="float32"):
    """SPH of the paper's cup filled to each of ``fills`` along the motion in ``motion_file``
    (optionally with a vibration (Hz, m/s^2)); returns a JSON-ready dict."""
    import jax
    import jax.numpy as jnp

    from jaxwaiter.liquid import geometry, motion, sph, validation

    d = np.load(motion_file)
    dt_m = float(d["t"][1] - d["t"][0])
    t_e = float(d["t_e"]) if "t_e" in d else float(d["t"][-1])
    mo = motion.from_arrays(dt_m, d["rot"], d["pos"], d["vel"], d["acc"], d["omega"], d["alpha"], d["gravity"])
    if vibration is not None:
        mo = motion.with_vibration(mo, vibration[0], vibration[1], t_e)
    cup = geometry.PAPER_CUP
    par = sph.SPHParams(dx=dx, c0=12.0, alpha=0.1)
    dtype = jnp.float32 if dtype_name == "float32" else jnp.float64
    stacked, counts = validation.stack_fillings(cup, fills, dx, par, dtype=dtype)
    t_end = t_e + t_after
    every = 10
    nb = int(np.ceil(t_end / float(par.dt) / every))
    # the stacked fillings run as one batch; the neighbour lists are rebuilt whenever a particle
    # has moved half the skin (sph.simulate's adaptive rebuild), so no neighbour is ever missed
    f = jax.jit(sph.simulate, static_argnums=(3, 4, 5))
    t0 = time.perf_counter()
    res = jax.block_until_ready(f(par, stacked, mo, nb, every, None))
    wall = time.perf_counter() - t0
    land = np.asarray(jax.vmap(sph.landing_points)(res.state))
    out = []
    for i, h in enumerate(fills):
        st_t = np.asarray(res.state.spill_time[i])
        sp = np.isfinite(st_t)
        out.append({
            "fill": float(h), "n_fluid": int(counts[i]), "n_spilled": int(sp.sum()),
            "spilled_mass_fraction": float(sp.sum() / counts[i]),
            "first_spill_time": float(st_t[sp].min()) if sp.any() else None,
            "landing_mean": [float(v) for v in np.nanmean(land[i][sp], axis=0)] if sp.any() else None,
            "landing_std": [float(v) for v in np.nanstd(land[i][sp], axis=0)] if sp.any() else None,
            "z_wall_max": float(np.max(np.asarray(res.records.z_wall[i]))),
            "overflow": bool(np.any(np.asarray(res.records.overflow[i]))),
        })
    steps = nb * every
    n_part = int(stacked.x0.shape[0] * stacked.x0.shape[1])
    return {"motion": os.path.basename(motion_file), "t_e": t_e, "t_end": t_end, "dx": dx, "dt": float(res.dt[0]),
                "steps": steps, "particles_total": n_part, "wall_s_incl_compile": wall,
                "particle_steps_per_s": n_part * steps / wall, "skin_ok": bool(np.all(np.asarray(res.skin_ok))),
                "n_rebuilds": int(np.max(np.asarray(res.n_rebuilds))),
                # a run that missed neighbours (skin) or dropped some (fixed list sizes) is no result
                "sound": bool(np.all(np.asarray(res.skin_ok))) and not any(f["overflow"] for f in out),
                "vibration": vibration, "fills": out}


def h_crit(case, min_fraction=0.0):
    """Smallest filling that spills (more than min_fraction of its particles), and the
    largest below it that does not."""
    spill = [f for f in case["fills"] if f["n_spilled"] > min_fraction * f["n_fluid"]]
    dry = [f for f in case["fills"] if f["n_spilled"] <= min_fraction * f["n_fluid"]]
    lo = max([f["fill"] for f in dry if not spill or f["fill"] < min(s["fill"] for s in spill)], default=None)
    return (lo, min([f["fill"] for f in spill], default=None))


