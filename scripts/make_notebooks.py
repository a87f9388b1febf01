"""Write the study notebooks (notebooks/0[1-3]_*.ipynb) from the cell sources below and, with
--execute, run them so that they are committed with outputs.

    python scripts/make_notebooks.py             # write the notebooks (no outputs)
    python scripts/make_notebooks.py --execute   # write and execute in place (JAXWAITER_QUICK
                                                 # in the environment selects the reduced size)

The test suite (tests/test_notebooks.py) executes every notebook in notebooks/ with
JAXWAITER_QUICK=1. Each notebook reads that variable in its first cell.
"""

from __future__ import annotations

import argparse
import os
import sys

import nbformat

HERE = os.path.dirname(os.path.abspath(__file__))
NB_DIR = os.path.join(os.path.dirname(HERE), "notebooks")

SETUP = """\
import os, time
import numpy as np
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
from IPython.display import Image, display
import jaxwaiter as jw

QUICK = os.environ.get("JAXWAITER_QUICK", "") not in ("", "0")   # reduced size (the test suite sets it)
N = 30 if QUICK else 150
CHUNK = 2 if QUICK else 8   # cases per compiled batch (one program per chunk size)
OUT = os.path.join("out", "notebooks")
os.makedirs(OUT, exist_ok=True)
print("quick" if QUICK else "full", "size: N =", N)"""

NB01 = [
    ("md", """# 01: The paper's Section 5 on the stand-in robot

Time-optimal waiter motion of two cups on a tray carried by a six-axis arm (an RX160 stand-in for
the paper's unpublished RX130L): set-up, the optimum, the paper's Figs. 3-7, point to point
against path following, and the question which friction coefficient reproduces the paper's 1.23 s.
Numbers depend on `QUICK` (the test suite runs N = 30; the committed outputs say which size made them)."""),
    ("code", SETUP),
    ("md", "## Set-up\nThe built-in `paper` scenario: robot, limits, cups, and the static margins at start and goal (<= 0 holds)."),
    ("code", """scen = jw.load_scenario("paper").replace(N=N)
from jaxwaiter.cli import summary
package_dir = os.path.dirname(jw.__file__)   # file paths printed relative to the installed package
print(summary(scen).replace(package_dir, "<jaxwaiter>"))"""),
    ("md", "## The optimum\nOne jit-compiled interior-point multiple-shooting solve (the first call compiles)."),
    ("code", """sol = jw.solve(scen)
print(sol.message)
print(f"t_e = {float(sol.t_e):.6f} s, {int(sol.inner_iterations)} Newton steps, solve {sol.solve_time:.1f} s, compile {sol.compile_time:.0f} s")
print(f"max violation {float(sol.max_violation):.1e} at the nodes, {float(sol.max_violation_fine):.1e} on the 10x finer grid")
print("active:", {k: f"{v:.0%}" for k, v in sol.active_fractions().items() if v > 0})"""),
    ("md", "## Figs. 3-7 of the paper\nJoint angles and normalised speeds, jerks, motor torques against limits, friction and normal forces, tipping and twisting torques against their limits."),
    ("code", """from jaxwaiter.plots import paper_figures
for path in paper_figures(scen, sol, OUT):
    display(Image(filename=path, width=640))"""),
    ("md", "## Point to point against path following\nThe paper's baseline: time-optimal along the straight joint-space line q0 -> qe with the same limits (paper: 1.23 s against 1.32 s on its robot)."),
    ("code", """sol_pf = jw.solve(scen.replace(path_following=True))
t_ptp, t_pf = float(sol.t_e), float(sol_pf.t_e)
print(f"point to point  {t_ptp:.4f} s   ({sol.message.split(':')[0]})")
print(f"path following  {t_pf:.4f} s   ({sol_pf.message.split(':')[0]})")
print(f"point to point is {100 * (1 - t_ptp / t_pf):.1f} % faster (paper: {100 * (1 - 1.23 / 1.32):.1f} %)")"""),
    ("md", """## The friction question
The paper does not publish mu0. A sweep over mu0 (one vmapped, jit-compiled solve per chunk of
cases) shows how the optimum depends on it, and where the stand-in reaches the paper's 1.23 s."""),
    ("code", """from jaxwaiter.studies.plots import crossing, plot_te_vs
mus = np.linspace(0.3, 1.0, 4 if QUICK else 15)
res = jw.sweep(scen, mu0=mus, chunk_size=CHUNK, progress=False)
print(res.table())
mu_star = crossing(res.params["mu0"], res.t_e, 1.23)
print("t_e = 1.23 s at mu0 =", "not in the swept range" if mu_star is None else f"{mu_star:.3f}")
display(Image(filename=plot_te_vs(res, "mu0", os.path.join(OUT, "t_e_vs_mu0.png")), width=560))"""),
]

NB02 = [
    ("md", """# 02: Sweeps: friction and tray layout

`jaxwaiter.sweep` solves one optimum per case with `jax.vmap` of the compiled solver, in chunks
written to disk as they finish (a rerun resumes), sharded over all local devices."""),
    ("code", SETUP),
    ("code", """scen = jw.load_scenario("paper").replace(N=N)
sweep_dir = os.path.join(OUT, "sweep_mu0")
mus = np.linspace(0.2, 1.0, 4 if QUICK else 17)
t0 = time.perf_counter()
res = jw.sweep(scen, mu0=mus, out=sweep_dir, chunk_size=CHUNK, progress=False)
print(f"{res.n_cases} cases in {time.perf_counter() - t0:.1f} s (a rerun reads them from {sweep_dir})")
print(res.table())"""),
    ("md", "Physics check: more friction never makes the optimum slower; at low friction the cups' slip limit is active, at high friction a robot limit takes over."),
    ("code", """t = res.t_e
print("t_e non-increasing in mu0:", bool(np.all(np.diff(t) <= 2e-5 * t[:-1])))
for mu, a, te in zip(res.params["mu0"], res.active, t):
    print(f"mu0 {mu:.2f}: t_e {te:.4f} s, active most: {a}")
from jaxwaiter.studies.plots import plot_te_vs
display(Image(filename=plot_te_vs(res, "mu0", os.path.join(OUT, "sweep_t_e_vs_mu0.png")), width=560))"""),
    ("md", "## Where on the tray should cup 1 stand?\nA product sweep over cup 1's footprint position (cup 2 stays); the white frame is the usable tray."),
    ("code", """ext = np.asarray(scen.tray_extent); r0 = float(scen.cups.footprint_radius[0])
nx, ny = (3, 3) if QUICK else (7, 5)
xs = np.linspace(ext[0] + r0, ext[1] - r0, nx)
ys = np.linspace(ext[2] + r0, 0.0, ny)     # the half of the tray not taken by cup 2
res_xy = jw.sweep(scen, {"x.cup1": xs, "y.cup1": ys}, chunk_size=CHUNK, progress=False)
print(res_xy.table())
from jaxwaiter.studies.plots import plot_position_heatmap
p = plot_position_heatmap(res_xy, "cup1", os.path.join(OUT, "t_e_over_position_cup1.png"), tray_extent=ext,
                          others={"cup2": np.asarray(scen.cups.position[1])})
display(Image(filename=p, width=560))"""),
    ("md", "Cases where cup 1 would overlap cup 2 are not excluded in this raw sweep; `design_layout` (notebook 03) keeps the cups apart."),
]

NB03 = [
    ("md", """# 03: Tray-layout design by gradient

The gradient of the optimal time with respect to the cup positions comes through the optimality
conditions of the solution (implicit function theorem on the KKT system, `jaxwaiter.solver.sensitivity`).
`design_layout` follows it with Adam and projects onto admissible layouts (cups on the tray,
apart from each other)."""),
    ("code", SETUP),
    ("code", """from jaxwaiter.studies.sensitivities import optimal_time_gradient
scen = jw.load_scenario("paper").replace(N=N)
sol, g = optimal_time_gradient(scen)   # one solve + reverse mode through the optimality conditions
print(sol.message)
print(f"t_e = {float(sol.t_e):.5f} s")
print("d t_e / d mu0 (each cup):", np.asarray(g.cups.mu0).round(4), "s")
print("d t_e / d position (m -> s):", np.asarray(g.cups.position).round(4).tolist())
print("d t_e / d mass (each cup):", np.asarray(g.cups.mass).round(4), "s/kg")"""),
    ("md", "Check one derivative against a central finite difference of re-solved optima:"),
    ("code", """h = 0.004
x1 = float(scen.cups.position[0, 0])
res = jw.sweep(scen, {"x.cup1": [x1 - h, x1 + h]}, chunk_size=CHUNK, progress=False)
fd = (res.t_e[1] - res.t_e[0]) / (2 * h)
print(f"d t_e / d x_cup1: implicit function theorem {float(g.cups.position[0, 0]):+.5f}, finite difference {fd:+.5f}")"""),
    ("md", "## Design"),
    ("code", """from jaxwaiter.studies.design import LayoutOptions, design_layout
lay = design_layout(scen, options=LayoutOptions(steps=5 if QUICK else 30, learning_rate=0.01, verbose=True))
print(f"t_e {lay.t_e_before:.5f} s -> {lay.t_e:.5f} s ({100 * (1 - lay.t_e / lay.t_e_before):.1f} % faster) in {lay.seconds:.0f} s")
print("positions before:", lay.positions_before.round(4).tolist())
print("positions after: ", lay.positions.round(4).tolist())"""),
    ("code", """ext = np.asarray(scen.tray_extent)
fig, ax = plt.subplots(figsize=(5, 4))
ax.plot([ext[0], ext[1], ext[1], ext[0], ext[0]], [ext[2], ext[2], ext[3], ext[3], ext[2]], "k-")
path = np.array([h["positions"] for h in lay.history])
for i, nm in enumerate(scen.cup_names):
    r0 = float(scen.cups.footprint_radius[i])
    ax.add_patch(plt.Circle(lay.positions_before[i], r0, fill=False, ls="--", color=f"C{i}"))
    ax.add_patch(plt.Circle(lay.positions[i], r0, fill=True, alpha=0.4, color=f"C{i}", label=nm))
    ax.plot(path[:, i, 0], path[:, i, 1], ".-", color=f"C{i}", lw=0.8)
ax.set_aspect("equal"); ax.set_xlabel("x, tray frame E [m]"); ax.set_ylabel("y [m]"); ax.legend()
ax.set_title(f"layout: t_e {lay.t_e_before:.3f} s (dashed) -> {lay.t_e:.3f} s")
fig.tight_layout(); fig.savefig(os.path.join(OUT, "layout_design.png"), dpi=110); plt.close(fig)
display(Image(filename=os.path.join(OUT, "layout_design.png"), width=480))"""),
    ("md", """## Verification in MuJoCo

Both layouts' optimal motions replayed with free cups in C MuJoCo (`jw.verify`, CPU), at the
optimiser's friction mu0 and slightly above it. The optimum rides the slip limit, and the
simulated contact (16 footprint spheres, elliptic cones) couples sliding with twisting like a
real footprint: the default contact model ("coupled", |f_t| + |M_z| / ((2/3) r0) <= mu0 f_z)
holds the cups at mu_sim = mu0, while under the paper's separate conditions
(`contact_model = "paper"`) they creep there and a few per cent more friction holds them. The
design is verified when the designed layout holds wherever the paper's does."""),
    ("code", """from jaxwaiter.verification.sweep import Sweep
mu0 = float(np.asarray(scen.cups.mu0)[0])
mus = (mu0, 1.05 * mu0, 1.10 * mu0)
held = {}
for label, sc, so in (("paper layout", scen, sol), ("designed layout", lay.scenario, lay.solution)):
    ver = jw.verify(sc, so, sweep=Sweep(mu=mus))
    slip = np.asarray(ver.slip_mm).max(axis=1)
    held[label] = slip <= 1.0
    for b, mu in enumerate(mus):
        print(f"{label:16s} mu_sim {mu:.3f}: slip {slip[b]:7.2f} mm, tilt {np.asarray(ver.tilt_deg)[b].max():5.2f} deg, "
              f"lift {np.asarray(ver.lift_mm)[b].max():5.2f} mm, fallen {bool(np.asarray(ver.fallen)[b].any())}")
print("designed layout holds wherever the paper layout holds:", bool(np.all(held["designed layout"] >= held["paper layout"])))"""),
]

NOTEBOOKS = {"01_paper_reproduction.ipynb": NB01, "02_sweeps.ipynb": NB02, "03_layout_design.ipynb": NB03}


def build(cells) -> nbformat.NotebookNode:
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.cells = [nbformat.v4.new_markdown_cell(src) if kind == "md" else nbformat.v4.new_code_cell(src) for kind, src in cells]
    return nb


def execute(path: str, timeout: int = 3600) -> None:
    from nbclient import NotebookClient

    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": os.path.dirname(NB_DIR)}}).execute()
    nbformat.write(relative_paths(nb), path)


def relative_paths(nb: nbformat.NotebookNode) -> nbformat.NotebookNode:
    """The committed outputs name files relative to the installed package (``<jaxwaiter>/...``),
    not by this machine's absolute path (warnings print their source file)."""
    import jaxwaiter

    package_dir = os.path.dirname(os.path.abspath(jaxwaiter.__file__))
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            if out.get("output_type") == "stream":
                out["text"] = out["text"].replace(package_dir, "<jaxwaiter>")
    return nb


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--execute", action="store_true", help="execute the notebooks in place")
    ap.add_argument("--only", default=None, help="a notebook file name")
    args = ap.parse_args(argv)
    for name, cells in NOTEBOOKS.items():
        if args.only and name != args.only:
            continue
        path = os.path.join(NB_DIR, name)
        nbformat.write(build(cells), path)
        print("wrote", path, flush=True)
        if args.execute:
            execute(path)
            print("executed", path, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
