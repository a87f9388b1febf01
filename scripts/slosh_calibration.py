"""The first-mode sloshing model against the SPH of the paper's cup: fillings x motions.

For every motion (analytic lateral pulses and sines, a diagonal move with a vertical shake, and
the cup-frame motions of solved trajectories saved as .npz) the SPH runs all fillings as one
stacked batch (adaptive neighbour lists: every run reports ``skin_ok`` and overflow, and a run
that fails either is marked unsound and left out of the fit). The model
(``jaxwaiter.liquid.slosh_model``) is driven by the same motion's specific force at the slosh
mass. Compared: the highest free surface at the wall over time (SPH: the highest fluid particle
within 1.5 dx of the wall; model: h + G |xs|), its maximum per case, and the time-series error
before the surface reaches the rim.

Calibration: per filling, four numbers fitted to all sound motions at once by least squares on
the wall-height time series (samples while the SPH surface is below the rim - dx):
``omega_scale`` (first-mode frequency / linear theory), ``zeta`` (damping ratio),
``gain_scale`` (rim gain / linear theory) and ``crest`` (a quadratic crest term:
eta = G a + crest (G a)^2 / R, with a = |xs| and R the free-surface radius, the amplitude
dependence of a steep wave's crest).

    python scripts/slosh_calibration.py [--dx 0.003] [--fills 0.02,0.03,0.04,0.05,0.06]
        [--motions step3,step6,sine4,sine2,diag,FILE.npz ...] [--out benchmarks/slosh_calibration_<platform>_<date>.json]

Prints a table and writes JSON (date, commit, device, per-case rows, the fitted parameters).
Needs jax, numpy, scipy (no MuJoCo).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)

G = 9.81
MOTION_DT = 0.002
"""Sample step (s) of the analytic motions."""


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def analytic_motion(name: str, t_end: float = 1.2) -> dict:
    """A pure translation of the upright cup (world acceleration [M, 3]) named by ``name``:
    step3 / step6: +a then -a along x for 0.15 s / 0.1 s each (a = 3 / 6 m/s^2);
    sine4 / sine2: a_x = 1.5 sin(2 pi 4 t) for 0.75 s / 3 sin(2 pi 2 t) for 1 s;
    diag: (+2, +2) then (-2, -2) m/s^2 for 0.2 s each in x and y, with a_z = 3 sin(2 pi 3 t)
    for 0.6 s."""
    m = math.ceil(t_end / MOTION_DT) + 2
    t = np.arange(m) * MOTION_DT
    a = np.zeros((m, 3))
    if name in ("step3", "step6"):
        amp, dur = (3.0, 0.15) if name == "step3" else (6.0, 0.1)
        a[t < dur, 0] = amp
        a[(t >= dur) & (t < 2 * dur), 0] = -amp
    elif name == "sine4":
        on = t < 0.75
        a[on, 0] = 1.5 * np.sin(2 * np.pi * 4.0 * t[on])
    elif name == "sine2":
        on = t < 1.0
        a[on, 0] = 3.0 * np.sin(2 * np.pi * 2.0 * t[on])
    elif name == "diag":
        a[t < 0.2, :2] = 2.0
        a[(t >= 0.2) & (t < 0.4), :2] = -2.0
        on = t < 0.6
        a[on, 2] = 3.0 * np.sin(2 * np.pi * 3.0 * t[on])
    else:
        raise ValueError(f"motion {name!r} is unknown: use step3, step6, sine4, sine2, diag or a .npz file")
    z = np.zeros((m, 3))
    return {"t": t, "rot": np.stack([np.eye(3)] * m), "pos": z, "vel": z, "acc": a, "omega": z, "alpha": z,
                "gravity": np.array([0.0, 0.0, -G]), "t_end": t_end}


def file_motion(path: str, t_after: float = 0.3) -> dict:
    """A cup-frame motion saved by ``jaxwaiter.liquid.study.save_motion`` (held at rest after
    its last sample for ``t_after``)."""
    d = dict(np.load(path))
    t_e = float(d["t_e"]) if "t_e" in d else float(d["t"][-1])
    d["t_end"] = min(float(d["t"][-1]), t_e + t_after)
    return d


def specific_force(mo: dict, h_slosh: float) -> np.ndarray:
    """[M, 3] s = R^T (a - g) + alpha x r + omega x (omega x r) at r = (0, 0, h_slosh) (C frame)."""
    r = np.array([0.0, 0.0, h_slosh])
    rt_a = np.einsum("mji,mj->mi", mo["rot"], mo["acc"] - mo["gravity"][None, :])
    w, al = mo["omega"], mo["alpha"]
    return rt_a + np.cross(al, r) + np.cross(w, np.cross(w, r))


def run_sph(mo: dict, fills, dx: float) -> dict:
    """SPH of every filling along one motion; wall height series [F, B] and the checks."""
    import jax
    import jax.numpy as jnp

    from jaxwaiter.liquid import geometry, motion, sph, validation

    par = sph.SPHParams(dx=dx, c0=12.0, alpha=0.1)
    stacked, counts = validation.stack_fillings(geometry.PAPER_CUP, fills, dx, par, dtype=jnp.float32)
    dt_m = float(mo["t"][1] - mo["t"][0])
    cm = motion.from_arrays(dt_m, mo["rot"], mo["pos"], mo["vel"], mo["acc"], mo["omega"], mo["alpha"], mo["gravity"])
    every = 10
    nb = int(np.ceil(mo["t_end"] / float(par.dt) / every))
    f = jax.jit(sph.simulate, static_argnums=(3, 4, 5))
    t0 = time.perf_counter()
    res = jax.block_until_ready(f(par, stacked, cm, nb, every, None))
    wall = time.perf_counter() - t0
    over = np.asarray(res.records.overflow).any(axis=-1)
    t = np.asarray(res.records.t[0], float)
    t = t[:, 0] if t.ndim > 1 else t  # the block times, one per record
    return {"t": t, "z_wall": np.asarray(res.records.z_wall, float),
                "n_spilled": np.asarray(res.records.n_spilled)[:, -1].astype(int), "counts": counts,
                "skin_ok": np.asarray(res.skin_ok).astype(bool), "overflow": over, "n_rebuilds": int(np.max(np.asarray(res.n_rebuilds))),
                "seconds": wall, "particles": int(stacked.x0.shape[0] * stacked.x0.shape[1]), "steps": nb * every}


class Params:
    """Calibration numbers of one filling (see the module doc)."""

    def __init__(self, omega_scale=1.0, zeta=None, gain_scale=1.0, crest=0.0):
        self.omega_scale, self.zeta, self.gain_scale, self.crest = omega_scale, zeta, gain_scale, crest

    def as_dict(self):
        return {"omega_scale": self.omega_scale, "zeta": self.zeta, "gain_scale": self.gain_scale, "crest": self.crest}


def model_wall_height(fill: float, s: np.ndarray, dt: float, p: Params, substeps: int = 4) -> np.ndarray:
    """[M] wall height h + G a + crest (G a)^2 / R of the (scaled) model under s [M, 3]."""
    import jax.numpy as jnp

    from jaxwaiter.liquid import geometry, slosh_model

    base = slosh_model.cup_model(geometry.PAPER_CUP, fill)
    model = slosh_model.SloshModel(base.omega * p.omega_scale, base.zeta if p.zeta is None else p.zeta, base.m_liquid,
                                   base.m_slosh, base.h_slosh, base.h_com, base.rim_gain * p.gain_scale, base.fill,
                                   base.h_cup, base.g)
    z = np.asarray(_simulate()(model, jnp.asarray(s), dt, substeps))
    ga = float(model.rim_gain) * np.sqrt(np.sum(z[:, :2] ** 2, axis=1))
    radius = float(geometry.PAPER_CUP.radius(fill))
    return fill + ga + p.crest * ga * ga / radius


_SIM = None


def _simulate():
    global _SIM
    if _SIM is None:
        import jax

        from jaxwaiter.liquid import slosh_model

        _SIM = jax.jit(lambda m, s, dt, sub: slosh_model.simulate(m, s, dt, substeps=sub), static_argnums=(3,))
    return _SIM


def fit_filling(fill: float, cases: list, dx: float, h_cup: float) -> tuple[Params, float, float]:
    """Least-squares fit of the four numbers to the SPH wall heights of ``cases`` (list of
    (s [M, 3], motion dt, SPH t [B], SPH z_wall [B])); returns (params, RMS before, RMS after) (m)."""
    from scipy.optimize import least_squares

    from jaxwaiter.liquid import geometry, slosh_model

    zeta0 = float(slosh_model.cup_model(geometry.PAPER_CUP, fill).zeta)

    def residuals(x, p_of=None):
        p = Params(math.exp(x[0]), math.exp(x[1]), math.exp(x[2]), x[3]) if p_of is None else p_of
        out = []
        for s, dt_m, t, zw in cases:
            tm = np.arange(s.shape[0]) * dt_m
            hm = np.interp(t, tm, model_wall_height(fill, s, dt_m, p))
            keep = zw < h_cup - dx
            out.append((hm - zw)[keep])
        return np.concatenate(out) if out else np.zeros(1)

    before = residuals(None, Params())
    x0 = np.array([0.0, math.log(max(zeta0, 1e-3) * 3), 0.0, 0.0])
    sol = least_squares(residuals, x0, x_scale=[0.05, 1.0, 0.2, 0.5], max_nfev=60)
    p = Params(math.exp(sol.x[0]), math.exp(sol.x[1]), math.exp(sol.x[2]), float(sol.x[3]))
    return p, float(np.sqrt(np.mean(before**2))), float(np.sqrt(np.mean(sol.fun**2)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.003, help="SPH particle spacing (m)")
    ap.add_argument("--fills", default="0.02,0.03,0.04,0.05,0.06", help="filling heights (m), comma separated")
    ap.add_argument("--motions", default="step3,step6,sine4,sine2,diag,benchmarks/paper_cup2_motion.npz",
                    help="analytic motion names and/or .npz cup-frame motions, comma separated")
    ap.add_argument("--t-end", type=float, default=1.2, help="duration of the analytic motions (s)")
    ap.add_argument("--out", default=None, help="JSON file")
    ap.add_argument("--series", default=None, help="also write the SPH wall-height series to this .npz")
    args = ap.parse_args(argv)

    import jax

    from jaxwaiter.liquid import geometry, slosh_model

    fills = [float(v) for v in args.fills.split(",")]
    for h in fills:
        geometry.PAPER_CUP.check_fill(h)
    names = [m.strip() for m in args.motions.split(",") if m.strip()]
    motions = {}
    for n in names:
        if n.endswith(".npz"):
            path = n if os.path.isabs(n) else os.path.join(ROOT, n)
            if not os.path.exists(path):
                ap.error(f"--motions: file {n!r} does not exist")
            motions[os.path.basename(n)[:-4]] = file_motion(path)
        else:
            try:
                motions[n] = analytic_motion(n, args.t_end)
            except ValueError as e:
                ap.error(f"--motions: {e}")
    dev = str(jax.devices()[0].device_kind if hasattr(jax.devices()[0], "device_kind") else jax.devices()[0])
    h_cup = geometry.PAPER_CUP.h_cup
    print(f"device: {dev}; dx = {args.dx} m; fills {fills}; motions {list(motions)}", flush=True)

    rows, per_fill = [], {h: [] for h in fills}
    runs, series = [], {}
    for name, mo in motions.items():
        r = run_sph(mo, fills, args.dx)
        dt_m = float(mo["t"][1] - mo["t"][0])
        runs.append({"motion": name, "seconds_incl_compile": r["seconds"], "particles": r["particles"], "steps": r["steps"],
                         "n_rebuilds": r["n_rebuilds"], "particle_steps_per_s": r["particles"] * r["steps"] / r["seconds"]})
        print(f"{name}: SPH {r['seconds']:.1f} s (incl. compile), {r['particles']} particles x {r['steps']} steps, "
              f"{r['n_rebuilds']} list builds", flush=True)
        for i, h in enumerate(fills):
            sound = bool(r["skin_ok"][i]) and not bool(r["overflow"][i])
            m = slosh_model.cup_model(geometry.PAPER_CUP, h)
            s = specific_force(mo, float(m.h_slosh))
            hm = model_wall_height(h, s, dt_m, Params())
            tm = np.arange(s.shape[0]) * dt_m
            sel = tm <= mo["t_end"]
            zw = r["z_wall"][i]
            rows.append({"motion": name, "fill": h, "sound": sound, "n_spilled": int(r["n_spilled"][i]), "n_fluid": int(r["counts"][i]),
                             "sph_wall_max": float(zw.max()), "model_wall_max": float(hm[sel].max()),
                             "sph_spills": bool(r["n_spilled"][i] > 0), "model_spills": bool(hm[sel].max() >= h_cup)})
            if sound:
                per_fill[h].append((s, dt_m, r["t"], zw))
        series[name] = {"t": r["t"], "z_wall": r["z_wall"], "skin_ok": r["skin_ok"], "overflow": r["overflow"]}

    # the model runs and the fit are sequential little programs: on the host CPU
    cpu = jax.devices("cpu")[0]
    if args.series:
        np.savez(args.series, fills=np.asarray(fills), **{f"{k}__{f}": v[f] for k, v in series.items() for f in v})
    with jax.default_device(cpu):
        return _fit_and_report(args, fills, motions, rows, per_fill, runs, dev, h_cup)


def _fit_and_report(args, fills, motions, rows, per_fill, runs, dev, h_cup) -> int:
    import jax

    from jaxwaiter.liquid import geometry, slosh_model

    fitted = {}
    for h in fills:
        if not per_fill[h]:
            continue
        p, rms0, rms1 = fit_filling(h, per_fill[h], args.dx, h_cup)
        fitted[h] = dict(p.as_dict(), rms_before=rms0, rms_after=rms1, motions=len(per_fill[h]),
                         zeta_theory=float(slosh_model.cup_model(geometry.PAPER_CUP, h).zeta))
        print(f"fill {h * 1e3:.0f} mm: omega x {p.omega_scale:.3f}, zeta {p.zeta:.4f}, gain x {p.gain_scale:.3f}, "
              f"crest {p.crest:.3f}; wall-height RMS {rms0 * 1e3:.2f} -> {rms1 * 1e3:.2f} mm", flush=True)
    for row in rows:
        h = row["fill"]
        if h in fitted:
            mo = motions[row["motion"]]
            dt_m = float(mo["t"][1] - mo["t"][0])
            m = slosh_model.cup_model(geometry.PAPER_CUP, h)
            s = specific_force(mo, float(m.h_slosh))
            p = Params(fitted[h]["omega_scale"], fitted[h]["zeta"], fitted[h]["gain_scale"], fitted[h]["crest"])
            tm = np.arange(s.shape[0]) * dt_m
            row["calibrated_wall_max"] = float(model_wall_height(h, s, dt_m, p)[tm <= mo["t_end"]].max())

    print("\n| motion | fill (mm) | SPH wall max (mm) | model (mm) | calibrated (mm) | SPH spilled | sound |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for row in rows:
        cal = row.get("calibrated_wall_max")
        print(f"| {row['motion']} | {row['fill'] * 1e3:.0f} | {row['sph_wall_max'] * 1e3:.1f} | {row['model_wall_max'] * 1e3:.1f} | "
              f"{'-' if cal is None else f'{cal * 1e3:.1f}'} | {row['n_spilled']} / {row['n_fluid']} | {row['sound']} |")

    date = datetime.date.today().isoformat()
    plat = jax.devices()[0].platform
    out = args.out or os.path.join(ROOT, "benchmarks", f"slosh_calibration_{plat}_{date}.json")
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    with open(out, "w") as fh:
        json.dump({"date": date, "commit": _commit(), "device": dev, "dx": args.dx, "fills": fills, "rim": h_cup, "runs": runs, "rows": rows,
                       "fitted": {f"{h:.4f}": v for h, v in fitted.items()}}, fh, indent=1)
    print("wrote", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
