"""Generate (and execute) notebooks/04_liquid.ipynb: python notebooks/make_04_liquid.py
(set JAXWAITER_QUICK=1 for the reduced size the test suite uses)."""

import os
import sys

import nbformat

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "scripts"))
from make_notebooks import build, execute  # noqa: E402  (the one notebook builder: cells, kernel, relative paths)

cells = [
    ("md", """# 04 Liquid-filled cups: sloshing model and SPH (paper Section 6)

The paper's cup 2 (conical, 46 / 72 mm diameters, 88 mm high) filled with water, carried along
the rigid-cup time optimum. This notebook shows (1) the mechanical first-mode model and its
frequency against the 3-D SPH, (2) SPH validation (dam break vs Martin & Moyce 1952), (3) the
free surface at the wall predicted by the model along the paper's optimum, and (4) the GPU SPH
study (critical filling height with and without the 5 Hz, 2 m/s^2 vibration) from
`benchmarks/liquid_study.json`. With `JAXWAITER_QUICK=1` every computation runs at a reduced size."""),
    ("code", """import json, os
import numpy as np
import matplotlib.pyplot as plt   # the notebook's inline backend shows every figure under its cell
import jax, jax.numpy as jnp
import jaxwaiter
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(jaxwaiter.__file__)))   # the checkout: benchmarks/ lives there
from jaxwaiter.liquid import geometry, slosh_model, validation, sph, motion
QUICK = os.environ.get("JAXWAITER_QUICK") == "1"
cup = geometry.PAPER_CUP
print("quick" if QUICK else "full", jax.devices())"""),
    ("md", "## 1. Mechanical model: first-mode frequency, slosh mass, rim gain over the filling height"),
    ("code", """fills = np.linspace(0.01, 0.07, 13)
models = [slosh_model.cup_model(cup, float(h)) for h in fills]
f1 = [slosh_model.natural_frequency_hz(m) for m in models]
fig, ax = plt.subplots(1, 2, figsize=(9, 3.2))
ax[0].plot(fills * 1e3, f1, "o-", label="model (equivalent cylinder)")
ref = os.path.join(ROOT, "benchmarks", "slosh_frequency.json")
if os.path.exists(ref):
    d = json.load(open(ref))
    ax[0].plot([r["fill"] * 1e3 for r in d["rows"]], [r["f_sph_hz"] for r in d["rows"]], "s", label=f"3-D SPH ({d['device']})")
ax[0].set(xlabel="filling height (mm)", ylabel="f1 (Hz)"); ax[0].legend(fontsize=8)
ax[1].plot(fills * 1e3, [float(m.m_slosh / m.m_liquid) for m in models], "o-")
ax[1].set(xlabel="filling height (mm)", ylabel="m1 / m_liquid")
fig.tight_layout()"""),
    ("md", "## 2. SPH validation: 2-D dam break against Martin & Moyce (1952)"),
    ("code", """n = 6 if QUICK else 12
T, Z, res = validation.dam_break_2d(a=0.05, n=n, t_star_end=2.6)
mm = validation.MARTIN_MOYCE_N2_2
plt.figure(figsize=(4.5, 3.2))
plt.plot(T, Z, label=f"SPH, dx = a/{n}")
plt.plot(mm[:, 0], mm[:, 1], "ko", label="Martin & Moyce 1952")
plt.xlabel("T = t sqrt(2g/a)"); plt.ylabel("Z = x / a"); plt.xlim(0, 2.7); plt.ylim(1, 4); plt.legend()
print("Z(T=2.5): SPH", np.interp(2.547, T, Z), "experiment", 2.995)"""),
    ("md", "## 3. Free surface at the wall along the paper's rigid optimum (mechanical model)"),
    ("code", """d = np.load(os.path.join(ROOT, "benchmarks", "paper_cup2_motion.npz"))
t, t_e = d["t"], float(d["t_e"])
step = 4 if QUICK else 1
rims = {}
plt.figure(figsize=(7, 3.5))
for h in [0.02, 0.026, 0.035, 0.045, 0.052, 0.06][:: (2 if QUICK else 1)]:
    m = slosh_model.cup_model(cup, h)
    r_c = np.array([0.0, 0.0, float(m.h_slosh)])
    om_w = np.einsum("tij,tj->ti", d["rot"], d["omega"]); al_w = np.einsum("tij,tj->ti", d["rot"], d["alpha"])
    r_w = np.einsum("tij,j->ti", d["rot"], r_c)
    a_p = d["acc"] + np.cross(al_w, r_w) + np.cross(om_w, np.cross(om_w, r_w))
    s = np.einsum("tji,tj->ti", d["rot"], a_p - d["gravity"][None])
    z = slosh_model.simulate(m, jnp.asarray(s[::step]), float(t[1] - t[0]) * step)
    rim = np.asarray(slosh_model.rim_height(m, z)); rims[h] = rim.max()
    plt.plot(t[::step], rim * 1e3, label=f"{h * 1e3:.0f} mm")
plt.axhline(88, color="k", ls="--"); plt.axvline(t_e, color="gray", ls=":")
plt.xlabel("t (s)"); plt.ylabel("surface at the wall (mm)"); plt.legend(fontsize=7, ncol=3)
print({f"{k * 1e3:.0f} mm": f"{v * 1e3:.1f} mm" for k, v in rims.items()})"""),
    ("md", "## 3b. Rigid optimum vs slosh-aware optimum (fill 50 mm, 5 mm margin), model rim maxima over fillings"),
    ("code", """fig, ax = plt.subplots(figsize=(6, 3.5))
for name, fn in [("rigid optimum (N=150)", "slosh_model_paper_rigid.json"), ("slosh-aware @ 50 mm (N=30)", "slosh_model_aware50.json")]:
    dd = json.load(open(os.path.join(ROOT, "benchmarks", fn)))
    ax.plot([m["fill"] * 1e3 for m in dd["model"]], [m["rim_max"] * 1e3 for m in dd["model"]], "o-", label=f"{name}, t_e {dd['t_e']:.4f} s")
    if "model_vibration" in dd:
        ax.plot([m["fill"] * 1e3 for m in dd["model_vibration"]], [m["rim_max"] * 1e3 for m in dd["model_vibration"]], "s--", label=name + " + 5 Hz, 2 m/s^2")
ax.axhline(88, color="k", ls="--", lw=1)
ax.set(xlabel="filling height (mm)", ylabel="model: highest surface at the wall (mm)"); ax.legend(fontsize=7)"""),
    ("md", """## 4. SPH along the trajectory

Quick mode: a coarse SPH of one filling over the first part of the motion (shows the pipeline).
Full results: the GPU study in `benchmarks/liquid_study.json` (scripts/liquid_study.py)."""),
    ("code", """dx = 0.008 if QUICK else 0.005
par = sph.SPHParams(dx=dx, c0=12.0, alpha=0.1)
st, counts = validation.stack_fillings(cup, [0.04], dx, par)
one = jax.tree_util.tree_map(lambda a: a[0], st)
mo = motion.from_arrays(float(t[1] - t[0]), d["rot"], d["pos"], d["vel"], d["acc"], d["omega"], d["alpha"], d["gravity"])
t_sim = 0.05 if QUICK else 0.5
r = jax.jit(sph.simulate, static_argnums=(3, 4))(par, one, mo, max(1, int(t_sim / float(par.dt) / 10)), 10)
plt.figure(figsize=(4.5, 3)); plt.plot(np.asarray(r.records.t), np.asarray(r.records.z_wall) * 1e3)
plt.xlabel("t (s)"); plt.ylabel("highest fluid at the wall (mm)")
print(counts, "particles; spilled", int(r.records.n_spilled[-1]))"""),
    ("code", """path = os.path.join(ROOT, "benchmarks", "liquid_study.json")
if os.path.exists(path):
    study = json.load(open(path))
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for name, c in study["cases"].items():
        ax.plot([f["fill"] * 1e3 for f in c["fills"]], [f["spilled_mass_fraction"] * 100 for f in c["fills"]], "o-", label=f"{name} (h_crit in {c['h_crit_bracket']})")
    ax.set(xlabel="filling height (mm)", ylabel="spilled (% of particles)", title=f"SPH study on {study['device']}")
    ax.legend(fontsize=7)
    for name, c in study["cases"].items():
        print(name, "t_e", round(c["t_e"], 4), "h_crit bracket", c["h_crit_bracket"],
              [(f["fill"], f["n_spilled"], f["first_spill_time"]) for f in c["fills"]])
else:
    print("benchmarks/liquid_study.json not present (run scripts/liquid_study.py on a GPU)")"""),
]


if __name__ == "__main__":
    out = os.path.join(HERE, "04_liquid.ipynb")
    nbformat.write(build(cells), out)
    execute(out, timeout=1800)
    print("wrote", out, file=sys.stderr)
