"""Generate (and execute) notebooks/05_compliance_obstacles.ipynb:
python notebooks/make_05_compliance_obstacles.py (set JAXWAITER_QUICK=1 for the reduced size the
test suite uses)."""

import os
import sys

import nbformat

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "scripts"))
from make_notebooks import build, execute  # noqa: E402  (the one notebook builder: cells, kernel, relative paths)

cells = [
    ("md", """# 05 Obstacles and flexible joints

(1) A wall across the path: the time-optimal motion lifts the tray over it, at a price in t_e;
the clearance of every link, the tray and the cup along the motion, and a frame of the
animation with the wall. (2) Flexible joints (a spring and a damper between motor and link,
`[compliance]`): a one-joint arm with a soft joint, the deflection along the compliance-aware
optimum and its price in t_e over the rigid one; then the paper's six-joint arm, both plans
replayed in C MuJoCo on the flexible arm. (3) Identification of the joint stiffness K
and damping D from motor and link angles recorded on C MuJoCo's flexible arm. With
`JAXWAITER_QUICK=1` the problems are smaller (fewer nodes, shorter recordings)."""),
    ("code", """import os, tempfile
import numpy as np
import matplotlib.pyplot as plt   # the notebook's inline backend shows every figure under its cell
import jax
from IPython.display import Image, display
import jaxwaiter as jw
from jaxwaiter._pytree import replace
from jaxwaiter.scenario.scenario import scenario_from_dict
from jaxwaiter.solver.status import Status
QUICK = os.environ.get("JAXWAITER_QUICK") == "1"
WORK = tempfile.mkdtemp()   # the robot files of the small arms below, the figures

def show(fig, name):   # a matplotlib figure as a PNG (jaxwaiter.plots draws off-screen)
    path = os.path.join(WORK, name)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    display(Image(filename=path))

status = lambda sol: Status(int(sol.status)).name
print("quick" if QUICK else "full", jax.devices())"""),
    ("md", """## 1. A wall across the path

A two-joint arm (base yaw, shoulder pitch; the shoulder slower) carries one cup a quarter turn
around its base. A box wall taller than the shoulder stands across the horizontal path: the
arm must lift the tray over it. The same problem with the wall out of reach (5 m away) is the
reference; both have the same structure, so one compilation serves both solves."""),
    ("code", """LIFTER = '''<robot name="lifter">
  <link name="base"/>
  <link name="turret"><inertial><origin xyz="0 0 0.05"/><mass value="2.0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="arm"><inertial><origin xyz="0.3 0 0"/><mass value="1.0"/>
    <inertia ixx="0.002" iyy="0.03" izz="0.03" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="plate"/>
  <joint name="yaw" type="revolute"><parent link="base"/><child link="turret"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1000" velocity="2"/></joint>
  <joint name="pitch" type="revolute"><parent link="turret"/><child link="arm"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 1 0"/><limit lower="-1.2" upper="1.2" effort="1000" velocity="2"/></joint>
  <joint name="plate_fixed" type="fixed"><parent link="arm"/><child link="plate"/><origin xyz="0.6 0 0"/></joint>
</robot>'''
open(os.path.join(WORK, "lifter.urdf"), "w").write(LIFTER)

def wall_scenario(distance, N=24):
    yaw, top = 0.75, 0.45   # the wall's direction from the base (rad) and its height (m)
    return scenario_from_dict({
        "name": "wall",
        "robot": {"file": "lifter.urdf", "ee_link": "plate", "limits": {"qdd_max": [6.0, 1.5], "qddd_max": [60.0, 15.0]}},
        "tray": {"extent": [-0.08, 0.08, -0.08, 0.08]},
        "cups": [{"name": "cup", "position": [0.0, 0.0], "mass": 0.2, "footprint_radius": 0.03, "mu0": 0.8, "height": 0.08}],
        "start": {"q": [0.0, 0.0]}, "goal": {"q": [1.5, 0.0]}, "ocp": {"N": N, "k": 1e-6},
        "obstacles": [{"name": "wall", "shape": "box", "center": [distance * np.cos(yaw), distance * np.sin(yaw), top / 2],
                       "half_size": [0.25, 0.02, top / 2], "cardan": [0.0, 0.0, yaw]}],
        "clearance": {"margin": 0.02, "link_radius": 0.03},
    }, base_dir=WORK)

N = 16 if QUICK else 24
free_scen, wall_scen = wall_scenario(5.0, N), wall_scenario(0.55, N)
free, wall = jw.solve(free_scen), jw.solve(wall_scen)
print(f"wall out of reach: t_e = {free.t_e:.4f} s ({status(free)})")
print(f"wall in the path:  t_e = {wall.t_e:.4f} s ({status(wall)}), {100 * (wall.t_e / free.t_e - 1):.1f} % slower")"""),
    ("code", """from jaxwaiter.plots import figures
figs = figures(wall_scen, wall)
show(figs.pop("fig8_clearance.png"), "clearance.png")
for f in figs.values():
    plt.close(f)
fig, ax = plt.subplots(1, 2, figsize=(9, 3.2), layout="constrained")
for s, lab in ((free, "no wall"), (wall, "wall")):
    ax[0].plot(s.time, s.q[:, 0], label=lab); ax[1].plot(s.time, s.q[:, 1], label=lab)
ax[0].set(xlabel="t (s)", ylabel="yaw q1 (rad)"); ax[1].set(xlabel="t (s)", ylabel="pitch q2 (rad)"); ax[1].legend()
show(fig, "joints.png")"""),
    ("md", "The animation draws the scenario's obstacles (here a frame in the middle of the detour, matplotlib renderer)."),
    ("code", """from jaxwaiter.animation import matplotlib_render
from jaxwaiter.animation.motion import motion
m = motion(wall_scen, wall, np.array([0.5 * wall.t_e]))
frame = next(matplotlib_render.frames(m, 720, 360, "wall: the tray over the wall"))
fig = plt.figure(figsize=(8, 4)); plt.imshow(frame); plt.axis("off")
show(fig, "frame.png")"""),
    ("md", """## 2. Flexible joints: deflection and the price in t_e

One joint turning a 0.3 m arm with a cup; the joint's stiffness K = 40 N m/rad and damping
D = 0.2 N m s/rad make it about 5 Hz with the cup. The compliance-aware optimum plans the
motor motion so that the link-side tray keeps the cup from slipping and the cup's residual
vibration after the stop stays below 0.3 m/s^2; the rigid optimum ignores the spring."""),
    ("code", """SPINNER = '''<robot name="spinner">
  <link name="base"/>
  <link name="arm"><inertial><origin xyz="0.1 0 0"/><mass value="1.0"/>
    <inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="plate"/>
  <joint name="yaw" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-6" upper="6" effort="1000" velocity="3.0"/></joint>
  <joint name="plate_fixed" type="fixed"><parent link="arm"/><child link="plate"/><origin xyz="0.3 0 0.05"/></joint>
</robot>'''
open(os.path.join(WORK, "spinner.urdf"), "w").write(SPINNER)
spin = scenario_from_dict({
    "name": "flex_spinner",
    "robot": {"file": "spinner.urdf", "ee_link": "plate", "limits": {"qddd_max": [60.0]}},
    "tray": {"extent": [-0.1, 0.1, -0.1, 0.1]},
    "cups": [{"position": [0.0, 0.0], "mass": 0.2, "footprint_radius": 0.03, "mu0": 0.5, "height": 0.05}],
    "start": {"q": [0.0]}, "goal": {"q": [1.5]}, "ocp": {"N": 16, "k": 0.0},
    "compliance": {"stiffness": 40.0, "damping": 0.2, "residual_acc_max": 0.3},
}, base_dir=WORK)
from jaxwaiter.dynamics.compliance import natural_frequencies
from jaxwaiter.solver.compliant import solve_compliant
print("natural frequency with the cup:", np.round(natural_frequencies(spin, spin.compliance), 2), "Hz")
rigid = jw.solve(replace(spin, compliance=None))
flex = solve_compliant(spin, jw.SolverOptions())
print(f"rigid optimum:            t_e = {rigid.t_e:.4f} s ({status(rigid)})")
print(f"compliance-aware optimum: t_e = {flex.t_e:.4f} s ({status(flex.solution)}), "
      f"{100 * (flex.t_e / rigid.t_e - 1):.1f} % slower")"""),
    ("code", """from jaxwaiter.plots import deflection_figure
display(Image(filename=deflection_figure(flex.solution, WORK)))"""),
    ("md", """### In C MuJoCo on the flexible arm

Both plans replayed on the flexible arm (the links driven through the joint springs and
dampers by the planned motor motion, free cups on the link-side tray): the paper's six-joint
arm (`paper_compliant`, N = 150; about 4 minutes of compilation and 1.5 minutes of iterations
on a 2-core CPU), or with `JAXWAITER_QUICK=1` the one-joint arm above. The rigid optimum does
not know the springs: its tray vibrates and the cups slip; the compliance-aware one holds
them, at a small price in t_e. Below: the tray's displacement by the joints' compliance along
the compliance-aware plan."""),
    ("code", """from jaxwaiter.verification.compliant import verify_compliant
from jaxwaiter.plots import tray_vibration_figure
if QUICK:   # the one-joint arm above
    arm_f, rigid_f, flex_f = spin, rigid, flex
else:       # the paper's six-joint arm with its assumed stiffness and damping
    arm_f = jw.load_scenario("paper_compliant")
    rigid_f = jw.solve(replace(arm_f, compliance=None))
    flex_f = solve_compliant(arm_f)
mu0 = np.asarray(arm_f.cups.mu0)
print(f"{'plan':<18}{'t_e (s)':>9}  {'status':<10}{'slip (mm)':>22}{'friction demand / mu0':>26}")
for name, plan in (("rigid optimum", rigid_f), ("compliance-aware", flex_f.solution)):
    rep = verify_compliant(arm_f, plan, arm_f.compliance)
    slip = ", ".join(f"{x:.2f}" for x in rep["slip_mm"])
    demand = ", ".join(f"{x:.2f}" for x in rep["friction_demand"] / mu0)
    print(f"{name:<18}{float(plan.t_e):>9.4f}  {status(plan):<10}{slip:>22}{demand:>26}")
print(f"price of compliance awareness: {100 * (flex_f.t_e / float(rigid_f.t_e) - 1):+.1f} % in t_e")
display(Image(filename=tray_vibration_figure(flex_f.motor, flex_f.solution, WORK)))"""),
    ("md", """## 3. Identifying K and D from motor and link angles

The spring and damper of section 2 are what a scenario assumes; on a real arm they are
measured. A recording of motor angles theta (motor encoders, link side of the gear) and link
angles q along an exciting motion gives, with the link model, one linear equation per sample
and joint: tau_link(q, q', q'') = K (theta - q) + D (theta' - q'). The data here come from C
MuJoCo's flexible arm (the links driven through position + velocity actuators kp = K,
kv = D) with encoder noise of 1 urad (motor) and 5 urad (link); the estimate is then checked on a
second motion it has not seen (its deflection simulated from its motor angles)."""),
    ("code", """from jaxwaiter.identification import compliance as ic
if QUICK:   # the one-joint arm of section 2
    arm, period, held_period = spin, 4.0, 2.0
else:       # the paper's six-joint arm with its assumed stiffness and damping
    arm, period, held_period = jw.load_scenario("paper_compliant"), 6.0, 3.0
q0 = np.asarray(arm.q0)
fit = ic.excitation(arm.robot, q_center=q0, period=period, harmonics=10, limit_fraction=0.8, seed=0)
held = ic.excitation(arm.robot, q_center=q0, period=held_period, harmonics=6, limit_fraction=0.7, seed=5)
rec = ic.simulate_flexible(arm, arm.compliance, fit, theta_noise=1e-6, q_noise=5e-6, seed=3)
rec_held = ic.simulate_flexible(arm, arm.compliance, held, theta_noise=1e-6, q_noise=5e-6, seed=4)
est = ic.identify_compliance(arm.robot, arm.cups, rec)
K, D = np.asarray(arm.compliance.stiffness), np.asarray(arm.compliance.damping)
print(f"{'joint':<10}{'K true':>10}{'K est':>12}{'err %':>8}{'std %':>8}{'D true':>9}{'D est':>9}{'err %':>8}{'std %':>8}")
for j, nm in enumerate(arm.robot.joint_names):
    print(f"{nm:<10}{K[j]:>10.6g}{est.stiffness[j]:>12.6g}{100 * (est.stiffness[j] / K[j] - 1):>8.3f}{100 * est.stiffness_std[j] / K[j]:>8.3f}"
          f"{D[j]:>9.4g}{est.damping[j]:>9.4g}{100 * (est.damping[j] / D[j] - 1):>8.2f}{100 * est.damping_std[j] / D[j]:>8.2f}")
print("[compliance] table:", est.table(float(arm.compliance.residual_acc_max)))"""),
    ("code", """val = ic.validate_compliance(arm.robot, arm.cups, est, rec_held)
j = int(np.argmax(est.deflection_rms))
fig, ax = plt.subplots(figsize=(8, 3.2), layout="constrained")
ax.plot(val["time"], 1e3 * val["deflection_measured"][:, j], label="measured (filtered)")
ax.plot(val["time"], 1e3 * val["deflection_predicted"][:, j], "--", label="predicted from the motor angles")
ax.set(xlabel="t (s)", ylabel="deflection (mrad)", title=f"Held-out motion, joint {arm.robot.joint_names[j]}"); ax.legend()
show(fig, "held_out.png")
print("deflection prediction error, % of its RMS per joint:", np.round(100 * val["relative_error"], 2))"""),
]


if __name__ == "__main__":
    out = os.path.join(HERE, "05_compliance_obstacles.ipynb")
    nbformat.write(build(cells), out)
    execute(out, timeout=1800)
    print("wrote", out, file=sys.stderr)
