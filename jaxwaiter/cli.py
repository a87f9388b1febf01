"""The ``jaxwaiter`` command line.

    jaxwaiter check SCENARIO          validate and print a summary (robot, limits, cups, static margins)
    jaxwaiter show SCENARIO --json    print the fully resolved scenario as JSON
    jaxwaiter solve SCENARIO --out DIR   time-optimal solve: solution.json, feedforward.csv, figures
    jaxwaiter sweep SCENARIO --mu0 0.2:1.0:32 --out DIR   one optimum per case (vmap, resumable)
    jaxwaiter identify DATA.csv --robot ROBOT --out MODEL.xml   identify the dynamic model from torques
    jaxwaiter identify DATA.csv --robot ROBOT --simulate          write synthetic data to DATA.csv
    jaxwaiter identify DATA.csv --compliance SCENARIO --out compliance.toml   joint stiffness and damping
    jaxwaiter verify DIR/solution.json [--sweep mu=0.2:1.0:64] [--backend mjx] [--out DIR]
                                      replay in MuJoCo with free cups: verify.json, slip plots
    jaxwaiter slosh DIR/solution.json --fill 0.020:0.060:9 [--model-only]
                                      liquid in the last cup: slosh model and SPH over fillings
    jaxwaiter animate DIR/solution.json --out motion.gif [--replay]   video of robot, tray and cups

SCENARIO is a built-in name (``paper``) or a TOML file. Errors in the input exit with status 2
and a message that names the field, the value and what would be valid.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np


def _fmt(v: float) -> str:
    return "inf" if not np.isfinite(v) else f"{v:.4g}"


_JOINT_COLUMNS = (  # (title, unit of a hinge joint, column width)
    ("q_min", "rad", 9), ("q_max", "rad", 9), ("qd_max", "rad/s", 9), ("qdd_max", "rad/s^2", 11), ("qddd_max", "rad/s^3", 11),
    ("tau_max", "N m", 9), ("visc", "N m s/rad", 13), ("coul", "N m", 8), ("arm", "kg m^2", 10), ("q0", "rad", 9), ("qe", "rad", 9),
)


def _joint_table(scenario, lim) -> list[str]:
    """The per-joint table of ``summary``: a title row, a unit row, one row per joint; the first
    column as wide as the longest joint name. Units are those of hinge joints (a slide joint's
    row is marked: its lengths are m, its forces N)."""
    r = scenario.robot
    w = max([len("joint")] + [len(n) for n in r.joint_names]) + 2
    rows = [f"{'joint':<{w}}" + "".join(f"{t:>{cw}}" for t, _, cw in _JOINT_COLUMNS),
            f"{'':<{w}}" + "".join(f"{'[' + u + ']':>{cw}}" for _, u, cw in _JOINT_COLUMNS)]
    for j, name in enumerate(r.joint_names):
        vals = [_fmt(lim[k][j]) for k in ("q_min", "q_max", "qd_max", "qdd_max", "qddd_max", "tau_max")]
        vals += [_fmt(float(r.damping[j])), _fmt(float(r.coulomb[j])), _fmt(float(r.armature[j]))]
        vals += [f"{float(scenario.q0[j]):.4f}", f"{float(scenario.qe[j]):.4f}"]
        row = f"{name:<{w}}" + "".join(f"{v:>{cw}}" for v, (_, _, cw) in zip(vals, _JOINT_COLUMNS))
        rows.append(row + ("  (slide joint: m, N)" if r.joint_types[j] != "hinge" else ""))
    return rows


def summary(scenario) -> str:
    """A readable multi-line summary of a scenario."""
    from .dynamics.kinematics import ee_pose, tray_pose
    from .dynamics.spatial import matrix_to_cardan
    from .scenario.scenario import static_margins

    r = scenario.robot
    lim = r.limits()
    lines = [
        f"scenario  {scenario.name}   ({scenario.source})",
        f"robot     {r.name}   file {r.source}",
        f"          {r.n_joints} joints, EE link {r.ee_link!r}, tray offset xyz {np.round(np.asarray(r.tray_pos), 4).tolist()}",
        f"ocp       N = {scenario.N}, k = {float(scenario.k):g}, contact model {scenario.contact_model}",
        "",
    ]
    lines.extend(_joint_table(scenario, lim))
    lines.append("")
    for label, q in (("start", scenario.q0), ("goal", scenario.qe)):
        fl, tr = ee_pose(r, q), tray_pose(r, q)
        lines.append(
            f"{label:<6} EE {np.round(np.asarray(fl.pos), 4).tolist()} m   tray {np.round(np.asarray(tr.pos), 4).tolist()} m"
            f"   tray Cardan {np.round(np.asarray(matrix_to_cardan(tr.rot)), 4).tolist()} rad"
        )
    lines.append("")
    if scenario.n_cups:
        wc = max([len("cup")] + [len(nm) for nm in scenario.cup_names]) + 2
        lines.append(
            f"{'cup':<{wc}}{'x [m]':>8}{'y [m]':>8}{'mass':>7}{'h_c':>7}{'r0':>7}{'mu0':>6}   static margins at start | goal (<= 0 holds)"
        )
        lines.append(f"{'':<{wc}}{'':>16}{'[kg]':>7}{'[m]':>7}{'[m]':>7}{'[-]':>6}")
        m0, me = static_margins(scenario, scenario.q0), static_margins(scenario, scenario.qe)
        c = scenario.cups
        for i, nm in enumerate(scenario.cup_names):
            marg = "  ".join(f"{k} {m0[k][i]:+.3f}|{me[k][i]:+.3f}" for k in ("lift", "slip", "tip", "twist"))
            lines.append(
                f"{nm:<{wc}}{float(c.position[i, 0]):>8.3f}{float(c.position[i, 1]):>8.3f}{float(c.mass[i]):>7.3f}"
                f"{float(c.com_height[i]):>7.3f}{float(c.footprint_radius[i]):>7.3f}{float(c.mu0[i]):>6.2f}   {marg}"
            )
    else:
        lines.append("no cups")
    if scenario.assumptions:
        lines.append("")
        lines.append("assumed (not published):")
        lines.extend(f"  {k}: {v}" for k, v in scenario.assumptions)
    return "\n".join(lines)


def _cmd_check(args) -> int:
    from .scenario.scenario import load_scenario

    scen = load_scenario(args.scenario)
    print(summary(scen))
    print("\nOK: scenario is valid; every cup rests at start and goal.")
    return 0


def _cmd_show(args) -> int:
    from .scenario.scenario import load_scenario, scenario_json

    scen = load_scenario(args.scenario)
    print(scenario_json(scen) if args.json else summary(scen))
    return 0


def _scenario_with_n(args):
    """The scenario of ``args.scenario`` with ``--N`` applied (None after printing an error)."""
    from ._pytree import replace
    from .scenario.scenario import load_scenario

    scen = load_scenario(args.scenario)
    if args.N is not None:
        if args.N < 2:
            print(f"jaxwaiter: error: --N = {args.N} is invalid: an integer >= 2", file=sys.stderr)
            return None
        scen = replace(scen, N=args.N)
    model = getattr(args, "contact_model", None)
    if model is not None:
        import jax.numpy as jnp

        from .dynamics.contact import contact_model_coupling

        scen = replace(scen, slip_twist_coupling=jnp.asarray(contact_model_coupling(model, "--contact-model")))
    return scen


def _cmd_solve(args) -> int:
    import time

    from ._pytree import replace
    from .io import write_solution
    from .plots import paper_figures
    from .solver.options import SolverOptions
    from .solver.solve import solve

    scen = _scenario_with_n(args)
    if scen is None:
        return 2
    if args.path_following:
        scen = replace(scen, path_following=True)
    from . import progress

    # progress (phases with elapsed seconds, one line per iteration) on a terminal only; the
    # iterations run as host-side chunks of cacheable programs (``solver/solve.py``)
    progress.configure(quiet=args.quiet)
    opts = SolverOptions(verbose=0 if args.quiet else 1, method=args.method).with_ip(max_iterations=args.max_iterations).with_al(max_outer=args.max_outer)
    mode = "path following on the joint-space line q0 -> qe" if scen.path_following else "point to point"
    print(f"solving {scen.name} ({mode}): {scen.robot.n_joints} joints, {scen.n_cups} cups, N = {scen.N}, "
          f"{scen.contact_model} contact model", flush=True)
    t0 = time.perf_counter()
    sol = solve(scen, options=opts)
    print(progress.summary("compile", "programs"), flush=True)
    if getattr(args, "fill", None) is not None:  # liquid-filled cup: slosh-aware optimum (jaxwaiter.liquid)
        from .liquid.workflow import solve_filled

        if not 0.0 < args.fill < 0.088:
            print(f"jaxwaiter: error: --fill = {args.fill} is invalid: a filling height in (0, 0.088) m (the paper's cup is 88 mm high)", file=sys.stderr)
            return 2
        write_solution(scen, sol, os.path.join(args.out, "rigid"))
        print(f"rigid optimum t_e {float(sol.t_e):.6f} s (written to {os.path.join(args.out, 'rigid')}); slosh-aware, fill {args.fill} m ...", flush=True)
        from .liquid.slosh_options import SloshOptions

        try:
            scales = {} if args.fill_omega_scales is None else {"omega_scales": tuple(float(w) for w in args.fill_omega_scales.split(","))}
            slosh = SloshOptions(gain_scale=args.fill_gain_scale, **scales)
        except ValueError as e:
            print(f"jaxwaiter: error: --fill-omega-scales / --fill-gain-scale: {e}", file=sys.stderr)
            return 2
        _, sol, res = solve_filled(scen, sol, args.fill, args.fill_margin, options=opts, slosh=slosh)
        print(f"slosh-aware t_e {res.t_e:.6f} s, rim max {res.rim_max * 1e3:.1f} mm, violation {res.max_violation:.1e}, "
              f"kkt {res.kkt:.1e}, {res.message}")
    compliant = scen.compliance is not None
    written, mu_link = scen, None
    if compliant:  # flexible joints: the compliance-aware optimum (solver/compliant.py)
        written, scen, sol, mu_link = _solve_compliant(args, scen, sol, opts)
    wall = time.perf_counter() - t0  # every solve of the command (rigid, then slosh- or compliance-aware)
    files = write_solution(written, sol, args.out)
    figs = [] if args.no_plots else paper_figures(scen, sol, args.out)
    if compliant and not args.no_plots:
        from .plots import deflection_figure, tray_vibration_figure

        figs += [deflection_figure(sol, args.out), tray_vibration_figure(scen, sol, args.out)]
    act = ", ".join(f"{k} {v:.0%}" for k, v in sol.active_fractions().items() if v > 0)
    closest = ", ".join(f"{k} {v:+.1e}" for k, v in sorted(sol.worst_margins().items(), key=lambda kv: -kv[1])[:4])
    print(
        f"\nstatus      {sol.message}\n"
        f"t_e         {float(sol.t_e):.6f} s\n"
        + (f"iterations  {int(sol.inner_iterations)} interior-point Newton steps\n" if opts.method == "ip" else
           f"iterations  {int(sol.outer_iterations)} outer, {int(sol.inner_iterations)} Newton steps\n") +
        f"violation   {float(sol.max_violation):.2e} at the nodes, {float(sol.max_violation_fine):.2e} on the {10}x finer grid\n"
        f"kkt         {float(sol.kkt):.2e}\n"
        f"time        {float(sol.solve_time):.2f} s solve, {float(sol.compile_time):.1f} s compile, {wall:.1f} s in all\n"
        f"active      {act or 'none'} of the nodes\n"
        f"closest     {closest} (largest normalised margin per group, <= 0 holds)\n"
        f"{_min_friction_line(written, sol.min_friction if mu_link is None else mu_link)}\n"
        f"wrote       {files['json']}, {files['csv']}" + (f", {len(figs)} figures" if figs else "")
    )
    return 0 if int(sol.status) in (0, 4) else 1


def _solve_compliant(args, scen, rigid, opts):
    """(scenario to write, motor scenario, Solution, each cup's smallest friction on the
    link-side tray) of the compliance-aware solve of a scenario
    with a [compliance] table, after writing the rigid optimum ``rigid`` to OUT/rigid. The
    written scenario is ``scen`` with its cups and its [compliance] table (substeps resolved),
    so that ``jaxwaiter verify`` replays the motor plan on the flexible arm."""
    from ._pytree import replace
    from .io import write_solution
    from .solver.compliant import solve_compliant
    from .solver.status import Status

    write_solution(scen, rigid, os.path.join(args.out, "rigid"))
    print(f"rigid optimum t_e {float(rigid.t_e):.6f} s (written to {os.path.join(args.out, 'rigid')}); the scenario has a "
          "[compliance] table: solving the compliance-aware problem (flexible joints, cup rows on the link-side tray) ...", flush=True)
    res = solve_compliant(scen, options=opts)
    sol = res.solution
    what = ("compliance-aware optimum" if int(sol.status) == int(Status.CONVERGED) else
            f"compliance-aware solve did not converge ({sol.message}); its last iterate")
    print(f"{what}: t_e {res.t_e:.6f} s ({res.dynamics.params.compliance.substeps} RK4 substeps): the motor "
          "motion below, with the cups as a rigid payload in its torques; joint deflections in extra_states", flush=True)
    return replace(scen, compliance=res.dynamics.params.compliance), res.motor, sol, res.min_friction


def _min_friction_line(scen, min_friction) -> str:
    """The solve summary's line on the smallest friction each cup needs by the contact model
    (``min_friction`` [k], None: unknown)."""
    mu = np.asarray(min_friction, dtype=float) if min_friction is not None else np.full(scen.n_cups, np.nan)
    cups = ", ".join(f"{nm} {m:.4f} (mu0 {float(m0):g})" for nm, m, m0 in zip(scen.cup_names, mu, np.asarray(scen.cups.mu0)))
    return f"friction    holds by the {scen.contact_model} contact model from mu = {cups or 'no cups'}"


def _cmd_sweep(args) -> int:
    import json
    import os

    from .solver.options import SolverOptions
    from .studies.plots import PAPER_T_E, crossing, plot_position_heatmap, plot_te_vs
    from .studies.sweep import parse_range, sweep

    scen = _scenario_with_n(args)
    if scen is None:
        return 2
    axes = {}
    if args.mu0:
        axes["mu0"] = parse_range(args.mu0, "--mu0")
    for item in args.param or []:
        name, sep, rng = item.partition("=")
        if not sep:
            print(f"jaxwaiter: error: --param {item!r} is invalid: NAME=START:STOP:COUNT, e.g. x.cup1=0.0:0.2:5", file=sys.stderr)
            return 2
        axes[name] = parse_range(rng, f"--param {name}")
    if not axes:
        print("jaxwaiter: error: no sweep axis: give --mu0 START:STOP:COUNT and/or --param NAME=START:STOP:COUNT", file=sys.stderr)
        return 2
    n_cases = 1
    for v in axes.values():
        n_cases = n_cases * len(v) if not args.zip else len(v)
    print(f"sweep {scen.name}: {n_cases} cases over {', '.join(axes)} (N = {scen.N}, {scen.contact_model} contact model, chunks of {args.chunk_size}); "
          f"rows -> {os.path.join(args.out, 'rows.jsonl')}", flush=True)
    res = sweep(scen, axes, product=not args.zip, out=args.out, chunk_size=args.chunk_size, batching=args.batching,
                options=SolverOptions(method=args.method).with_ip(max_iterations=args.max_iterations).with_al(max_outer=args.max_outer), progress=not args.quiet,
                cluster=args.ray)
    table = res.table()
    print(table)
    with open(os.path.join(args.out, "table.txt"), "w") as fh:
        fh.write(table + "\n")
    figs, summary = [], {"n_cases": res.n_cases, "n_ok": int(res.ok.sum()), "seconds": res.seconds, "contact_model": scen.contact_model}
    if args.plots:
        names = list(axes)
        if len(names) == 1:
            figs.append(plot_te_vs(res, names[0], os.path.join(args.out, f"t_e_vs_{names[0]}.png"),
                                   level=PAPER_T_E if names[0].startswith("mu0") else None))
        for cup in scen.cup_names:
            if f"x.{cup}" in axes and f"y.{cup}" in axes and not args.zip:
                others = {c: np.asarray(scen.cups.position[i]) for i, c in enumerate(scen.cup_names) if c != cup}
                figs.append(plot_position_heatmap(res, cup, os.path.join(args.out, f"t_e_over_position_{cup}.png"),
                                                  tray_extent=scen.tray_extent, others=others))
    if "mu0" in axes and len(axes) == 1:
        summary["mu0_at_paper_t_e"] = crossing(res.params["mu0"], res.t_e, PAPER_T_E)
        summary["paper_t_e"] = PAPER_T_E
    with open(os.path.join(args.out, "summary.json"), "w") as fh:
        json.dump(summary, fh, indent=1)
    print(f"\n{summary['n_ok']}/{res.n_cases} cases solved in {res.seconds:.1f} s"
          + (f"; t_e = {PAPER_T_E} s (the paper's) at mu0 = {summary['mu0_at_paper_t_e']:.3f}" if summary.get("mu0_at_paper_t_e") else "")
          + (f"; wrote {len(figs)} figures" if figs else ""))
    return 0 if summary["n_ok"] == res.n_cases else 1
def _cmd_identify_compliance(args) -> int:
    from .identification.compliance import (
        identify_compliance_file,
        simulate_compliance_file,
    )
    from .scenario.scenario import load_scenario

    scen = load_scenario(args.compliance)
    if args.simulate:
        res = simulate_compliance_file(args.data, scen, rate_hz=1000.0 if args.rate is None else args.rate,
                                       period=6.0 if args.period is None else args.period,
                                       q_noise=5e-6 if args.q_noise is None else args.q_noise, seed=args.seed)
        print(f"wrote       {res['csv']} ({res['samples']} samples of C MuJoCo's flexible arm, K and D of {args.compliance})")
        return 0
    if not args.out:
        print("jaxwaiter: error: --out = None is invalid: the [compliance] table to write (e.g. compliance.toml), or --simulate", file=sys.stderr)
        return 2
    rep = identify_compliance_file(args.data, scen, args.out, cutoff_hz=40.0 if args.cutoff is None else args.cutoff,
                                   validate=args.validate)
    val = rep.get("validation")
    print(f"data        {rep['data']}: {rep['n_samples']} samples, low-pass {rep['cutoff_hz']:g} Hz")
    print(f"\n{'joint':<22}{'K N m/rad':>12}{'std %':>7}{'D N m s/rad':>13}{'std %':>7}{'cond':>7}"
          + (f"{'deflection err %':>18}" if val else ""))
    for nm in scen.robot.joint_names:
        k, d = rep["stiffness"][nm], rep["damping"][nm]
        print(f"{nm:<22}{k:>12.5g}{100 * rep['stiffness_std'][nm] / abs(k):>7.2f}{d:>13.4g}"
              f"{100 * rep['damping_std'][nm] / max(abs(d), 1e-300):>7.1f}{rep['cond'][nm]:>7.3g}"
              + (f"{100 * val['deflection_relative_error'][nm]:>18.2f}" if val else ""))
    print(f"\nwrote       {rep['table_file']} ([compliance] table), {rep['report_file']}")
    return 0


def _cmd_identify(args) -> int:
    from .identification.workflow import (
        identify_file,
        load_for_identification,
        simulate_file,
    )

    if args.compliance:
        return _cmd_identify_compliance(args)
    if not args.robot:
        print("jaxwaiter: error: --robot = None is invalid: the nominal robot (a built-in name or a robot file)", file=sys.stderr)
        return 2
    robot = load_for_identification(args.robot, ee_link=args.ee_link, coulomb_eps=args.coulomb_eps)
    if args.simulate:
        print(f"simulating {robot.name}: {args.perturbation:.0%} perturbed model, noise {args.noise:g} tau_max, "
              f"{args.steps} excitation steps (first call compiles)", flush=True)
        res = simulate_file(args.data, robot, perturbation=args.perturbation, noise=args.noise,
                            q_noise=0.0 if args.q_noise is None else args.q_noise,
                            rate_hz=100.0 if args.rate is None else args.rate,
                            period=10.0 if args.period is None else args.period, steps=args.steps, derivatives=not args.no_derivatives,
                            seed=args.seed)
        print(f"wrote       {res['csv']} ({res['samples']} samples), {res['truth']}\n"
              f"excitation  cond(W_b) {res['cond_initial']:.4g} -> {res['cond_base_regressor']:.4g}, "
              f"limit use {', '.join(f'{k} {v:.2f}' for k, v in res['limit_use'].items())}")
        return 0
    if not args.out:
        print("jaxwaiter: error: --out = None is invalid: the model file to write (e.g. identified.xml), or --simulate", file=sys.stderr)
        return 2
    rep = identify_file(args.data, robot, args.out, cutoff_hz=10.0 if args.cutoff is None else args.cutoff,
                        validate=args.validate, folds=args.folds)
    ident = rep["identification"]
    print(f"data        {rep['data']}: {rep['n_samples']} samples, derivatives {rep['derivatives']}")
    print(f"base        {rep['base_rank']} base parameters of {13 * robot.n_joints} (rank tolerance {rep['rank_tolerance']:.2g}), "
          f"cond(W_b) {rep['cond_base_regressor']:.4g}")
    print(f"\n{'value':>13} {'std':>10} {'std %':>7}   base parameter")
    for nm, v, sd in zip(ident.base.names, ident.values, ident.std):
        print(f"{v:>13.6g} {sd:>10.2g} {100 * sd / max(abs(v), 1e-300):>7.2f}   {nm}")
    if not rep["consistent"]:
        bad = {k: v for k, v in rep["pseudo_inertia_min_eig"].items() if v <= 0}
        print(f"jaxwaiter: error: identified base parameters = {len(ident.values)} values admit no physically consistent "
              f"model near the nominal one (links {sorted(bad)} non-positive pseudo-inertia): more or more exciting data; "
              f"report {rep['report_file']}", file=sys.stderr)
        return 1
    fit, rl = rep["fit"], rep["reload"]
    print(f"\nconsistent  fitted to the data: chi2 increase over the base estimate {fit['chi2_increase']:.4g} "
          f"(noise explains up to {fit['chi2_limit']:.4g}; expected <= {fit['chi2_increase_expected']}), "
          f"{'converged' if fit['converged'] else 'NOT CONVERGED'} in {fit['newton_steps']} Newton steps")
    print(f"\n{'joint':<22}{'sigma':>10}{'res base':>10}{'res model':>10}{'model/base':>11}")
    for j, nm in enumerate(robot.joint_names):
        print(f"{nm:<22}{ident.sigma[j]:>10.4g}{ident.residual_rms[j]:>10.4g}{fit['residual_rms_model'][nm]:>10.4g}"
              f"{fit['residual_ratio'][nm]:>11.4f}")
    val = rep.get("validation")
    if val is not None:
        print(f"\nvalidation  {val['source']} ({val['n_samples']} samples): torque prediction RMS (N m)")
        print(f"{'joint':<22}{'identified':>11}{'nominal':>10}{'ratio':>8}")
        for nm in robot.joint_names:
            a, b = val["rms_identified"][nm], val["rms_nominal"][nm]
            print(f"{nm:<22}{a:>11.4g}{b:>10.4g}{a / max(b, 1e-300):>8.3f}")
    print(f"\nwrote       {rep['model_file']}, {rep['report_file']}\n"
          f"reload      standard parameters differ by {rl['max_abs']:.2g} at most; torques on the data by "
          f"{rl['max_torque_difference']:.2g} N m from the identified base model; C MuJoCo's mj_inverse of the file by "
          f"{rl['mujoco_max_torque_difference']:.2g} N m from the fit")
    if rep["failures"]:
        print("jaxwaiter: WARNING: the model file does NOT reproduce the data:\n" + "\n".join(f"  - {f}" for f in rep["failures"]),
              file=sys.stderr)
        return 1 if args.check else 0
    print("check       the model file reproduces the data" + (" and predicts held-out torques better than the nominal model" if val else ""))
    return 0


def _add_identify_parser(sub) -> None:
    i = sub.add_parser("identify", help="identify base parameters from measured torques; write a model file")
    i.add_argument("data", help="CSV: time, q_<joint>, [qd_<joint>, qdd_<joint>], tau_<joint> (feedforward.csv layout)")
    i.add_argument("--robot", default=None, help=_robot_help("nominal robot") + " (required without --compliance)")
    i.add_argument("--compliance", default=None, metavar="SCENARIO",
                   help="identify joint stiffness and damping instead: DATA has time, theta_<joint> (motor), q_<joint> (link) "
                        "columns; the scenario's arm and cups are the link model; --out gets a [compliance] table")
    i.add_argument("--ee-link", default=None, help="EE body of the chain (default: the file's last body)")
    i.add_argument("--out", default=None, help="model file to write (MJCF); a JSON report goes next to it")
    i.add_argument("--cutoff", type=float, default=None, help="low-pass cutoff (Hz) when qd/qdd come from q (default 10; "
                   "with --compliance 40: above the arm's natural frequencies)")
    i.add_argument("--coulomb-eps", type=float, default=0.01, help="speed (rad/s) of the smooth Coulomb friction")
    i.add_argument("--validate", default=None, help="second CSV (same layout) not fitted: torque prediction RMS of the model vs the nominal")
    i.add_argument("--folds", type=int, default=5, help="cross-validation time blocks when there is no --validate file (0: none)")
    i.add_argument("--check", action="store_true", help="exit 1 when the model file does not reproduce the data (see the report's failures)")
    i.add_argument("--simulate", action="store_true", help="write synthetic data to DATA instead of identifying")
    i.add_argument("--perturbation", type=float, default=0.1, help="--simulate: relative perturbation of the true model")
    i.add_argument("--noise", type=float, default=0.005, help="--simulate: torque noise std as a fraction of tau_max")
    i.add_argument("--q-noise", type=float, default=None, help="--simulate: position noise std (rad; default 0, with --compliance 5e-6 on q)")
    i.add_argument("--rate", type=float, default=None, help="--simulate: sampling rate (Hz; default 100, with --compliance 1000)")
    i.add_argument("--period", type=float, default=None, help="--simulate: trajectory duration (s; default 10, with --compliance 6)")
    i.add_argument("--steps", type=int, default=100, help="--simulate: excitation optimiser steps (0: random Fourier)")
    i.add_argument("--no-derivatives", action="store_true", help="--simulate: omit qd_/qdd_ columns")
    i.add_argument("--seed", type=int, default=0, help="--simulate: random seed")
    i.set_defaults(func=_cmd_identify)
def _cmd_verify(args) -> int:
    import dataclasses
    import json
    import os

    from .io import read_solution
    from .verification.api import verify
    from .verification.sweep import Sweep, parse_sweep
    from .verification.verdict import Thresholds, case_verdict, verdict

    scen, sol = read_solution(args.solution)
    for flag, v in (("--max-slip", args.max_slip), ("--max-tilt", args.max_tilt), ("--max-twist", args.max_twist)):
        if not (np.isfinite(v) and v > 0):  # before the replay
            print(f"jaxwaiter: error: {flag} = {v} is invalid: a positive number (mm for slip, deg for tilt and twist)", file=sys.stderr)
            return 2
    th = Thresholds(args.max_slip, args.max_tilt, args.max_twist)
    axes = dict(parse_sweep(s) for s in args.sweep)
    sweep = Sweep(**axes) if axes else None
    out = args.out or (os.path.dirname(os.path.abspath(args.solution)) if not os.path.isdir(args.solution) else args.solution)
    os.makedirs(out, exist_ok=True)
    n = 1
    for v in axes.values():
        n *= len(v)
    flexible = scen.compliance is not None and not args.rigid_arm
    if flexible and (sweep is not None or args.backend != "cpu" or args.record_every != 1):
        print("jaxwaiter: error: --sweep, --backend mjx and --record-every are invalid for the replay on the flexible arm "
              "(the scenario has a [compliance] table; the nominal case in C MuJoCo): pass --rigid-arm to replay on the rigid arm", file=sys.stderr)
        return 2
    arm = ("the flexible arm (the scenario's [compliance] table: the links driven through the joint springs by the planned "
           "motor motion; --rigid-arm for the rigid arm)" if flexible else "the rigid arm")
    print(f"verifying {scen.name} (t_e = {float(sol.t_e):.4f} s, {scen.contact_model} contact model) in MuJoCo on {arm}, "
          f"backend {args.backend}, {n} cases", flush=True)
    from . import progress

    with progress.phase(f"replaying {n} case{'s' * (n != 1)} in MuJoCo ({args.backend}, {'flexible' if flexible else 'rigid'} arm)"):
        if flexible:
            from .verification.compliant import verification

            res = verification(scen, sol)
        else:
            res = verify(scen, sol, backend=args.backend, sweep=sweep, record_every=args.record_every)
    held, line = verdict(res, th)
    d = res.to_dict()
    d["verdict"] = {"holds": held, "line": line, "thresholds": dataclasses.asdict(th)}
    d["arm"] = "flexible" if flexible else "rigid"
    for b, case in enumerate(d["cases"]):
        case["verdict"] = case_verdict(res, b, th).word
    with open(os.path.join(out, "verify.json"), "w") as fh:
        json.dump(d, fh, indent=1)
    worst = np.max(res.slip_mm, axis=1)
    print(f"{'case':>5}  {'mu':>7} {'scale':>6} {'mass':>7}   max slip mm  tilt deg  lift mm  twist deg  fallen")
    c = res.cases
    for b in range(min(c.n_cases, 40)):
        print(
            f"{b:>5}  {float(np.max(c.mu[b])):>7.4f} {float(c.scale[b]):>6.3f} {float(np.max(c.mass[b])):>7.4f}   {worst[b]:>11.3f}"
            f"  {float(np.max(res.tilt_deg[b])):>8.3f}  {float(np.max(res.lift_mm[b])):>7.3f}  {float(np.max(res.twist_deg[b])):>9.3f}  {bool(np.any(res.fallen[b]))}"
        )
    print(f"contact wrench, case {res.wrench_case}: RMS |f_sim - f_model| / (m g) = {np.round(res.force_rms, 4).tolist()}, "
          f"moment / (m g r0) = {np.round(res.moment_rms, 4).tolist()}")
    figs = [] if args.no_plots else _verify_plots(res, out)
    print(f"wrote {os.path.join(out, 'verify.json')}" + (f", {', '.join(figs)}" if figs else ""))
    print(line)
    return 1 if args.check and not held else 0


def _verify_plots(res, out: str) -> list[str]:
    """slip_vs_<axis>.png for every swept axis (max slip over the cups, one line per setting of
    the other axes), and slip_vs_time.png of the first case."""
    import os

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [a for a, _ in res.axes]
    vals = [v for _, v in res.axes]
    worst = np.max(res.slip_mm, axis=1)
    files = []
    if names:
        grid = worst.reshape([len(v) for v in vals])
        for i, (name, v) in enumerate(zip(names, vals)):
            fig, ax = plt.subplots(figsize=(6, 4))
            moved = np.moveaxis(grid, i, -1).reshape(-1, len(v))
            others = [(n2, v2) for j, (n2, v2) in enumerate(zip(names, vals)) if j != i]
            labels = [", ".join(f"{o[0]} {o[1][k]:.4g}" for o, k in zip(others, combo)) for combo in np.ndindex(*[len(o[1]) for o in others])] if others else [None]
            for row, label in list(zip(moved, labels))[:12]:
                ax.semilogy(v, np.maximum(row, 1e-4), "o-", ms=3, label=label)
            ax.axhline(1.0, color="k", lw=0.8, ls="--", label="1 mm")
            ax.set_xlabel({"mu": "simulated friction mu", "scale": "time scaling (>1 faster)"}.get(name, name))
            ax.set_ylabel("max slip of the cups (mm)")
            ax.legend()
            fig.tight_layout()
            path = os.path.join(out, f"slip_vs_{name}.png")
            fig.savefig(path, dpi=120)
            plt.close(fig)
            files.append(path)
    fig, ax = plt.subplots(figsize=(6, 4))
    for i, nm in enumerate(res.cup_names):
        ax.plot(res.time, res.slip_t_mm[0, :, i], label=nm)
    ax.set_xlabel("time from the start of the trajectory (s)")
    ax.set_ylabel("slip on the tray (mm), case 0")
    ax.legend()
    fig.tight_layout()
    path = os.path.join(out, "slip_vs_time.png")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return files + [path]


def _scenario_help() -> str:
    from .scenario.scenario import BUILTIN_SCENARIOS

    return f"built-in scenario ({', '.join(BUILTIN_SCENARIOS)}) or a scenario TOML file"


def _robot_help(what: str) -> str:
    from .model.loader import BUILTIN_ROBOTS

    return f"{what}: built-in robot ({', '.join(BUILTIN_ROBOTS)}) or an MJCF (.xml) / URDF (.urdf) file"


# ---- animate (video of a solution) -------------------------------------------------------------
def _cmd_animate(args) -> int:
    from .animation import AnimationOptions, animate
    from .animation.video import video_format
    from .io import read_solution

    opts = AnimationOptions(fps=args.fps, duration=args.duration, width=args.width, height=args.height,
                            backend=args.backend, replay=args.replay, rigid_arm=args.rigid_arm).validate()
    video_format(args.out)  # a bad name or .mp4 without ffmpeg fails before the solution is read
    scen, sol = read_solution(args.solution)
    res = animate(scen, sol, args.out, opts)
    if res.fallback_reason:
        print(f"jaxwaiter: note: {res.fallback_reason}; drew with matplotlib instead", file=sys.stderr)
    print(f"wrote {res.path}: {res.frames} frames, {res.seconds:.2f} s at {args.fps:g} fps, {args.width}x{args.height}, "
          f"{res.backend} renderer" + (", cups from the MuJoCo replay" if args.replay else "")
          + (" on the flexible arm" if res.flexible_arm else ""))
    return 0


def _add_animate_parser(sub) -> None:
    a = sub.add_parser("animate", help="video (.gif, or .mp4 with ffmpeg) of a solution: robot, tray and cups in 3-D")
    a.add_argument("solution", help="solution.json written by `jaxwaiter solve` (or its directory)")
    a.add_argument("--out", required=True, help="video file to write: .gif (always) or .mp4 (needs ffmpeg)")
    a.add_argument("--fps", type=float, default=25.0, help="frames per second")
    a.add_argument("--duration", type=float, default=None, help="playing time (s); default: real time")
    a.add_argument("--width", type=int, default=640, help="frame width (pixels)")
    a.add_argument("--height", type=int, default=480, help="frame height (pixels)")
    a.add_argument("--backend", choices=("auto", "mujoco", "matplotlib"), default="auto",
                   help="renderer: MuJoCo's offscreen renderer (EGL, then OSMesa), matplotlib 3-D, or auto (MuJoCo where it opens)")
    a.add_argument("--replay", action="store_true", help="cups as simulated in the MuJoCo verification replay (free cups)")
    a.add_argument("--rigid-arm", action="store_true",
                   help="with --replay of a scenario with a [compliance] table: the rigid arm (default: the flexible arm, drawn at its link angles)")
    a.set_defaults(func=_cmd_animate)


# ---- end animate --------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``jaxwaiter`` command."""
    p = argparse.ArgumentParser(prog="jaxwaiter", description="Time-optimal waiter motion in JAX.")
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("check", help="validate a scenario and print a summary")
    c.add_argument("scenario", help=_scenario_help())
    c.set_defaults(func=_cmd_check)
    s = sub.add_parser("show", help="print the fully resolved scenario")
    s.add_argument("scenario", help=_scenario_help())
    s.add_argument("--json", action="store_true", help="JSON with every number the optimisation uses")
    s.set_defaults(func=_cmd_show)
    v = sub.add_parser("solve", help="solve the time-optimal motion; write solution.json, feedforward.csv, figures")
    v.add_argument("scenario", help=_scenario_help())
    v.add_argument("--out", required=True, help="output directory")
    v.add_argument("--N", type=int, default=None, help="override the number of intervals")
    v.add_argument("--method", choices=("ip", "al"), default="ip", help="interior point (default) or augmented Lagrangian")
    v.add_argument("--max-iterations", type=int, default=200, help="interior-point iteration limit")
    v.add_argument("--max-outer", type=int, default=40, help="augmented-Lagrangian outer iteration limit (--method al)")
    v.add_argument("--path-following", action="store_true", help="time-optimal along the straight joint-space line (the paper's baseline)")
    v.add_argument("--contact-model", choices=("coupled", "paper"), default=None,
                   help="override [ocp] contact_model: coupled (default; |f_t| + |M_z| / ((2/3) r0) <= mu0 f_z, holds in MuJoCo "
                        "at mu0) or paper (separate slip and twist conditions)")
    v.add_argument("--quiet", action="store_true", help="no progress lines")
    v.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    v.add_argument("--fill", type=float, default=None, help="filling height (m) of the last cup: slosh-aware optimum (jaxwaiter.liquid)")
    v.add_argument("--fill-margin", type=float, default=0.005, help="free surface at least this far below the rim (m)")
    v.add_argument("--fill-omega-scales", default=None,
                   help="first-mode frequencies / linear theory the slosh rows must all hold for (default 0.90,0.95,1.0)")
    v.add_argument("--fill-gain-scale", type=float, default=None, help="rim gain / linear theory (default: the SPH-calibrated one)")
    v.set_defaults(func=_cmd_solve)
    w = sub.add_parser("sweep", help="one optimum per case of a parameter grid (vmap, chunked, resumable)")
    w.add_argument("scenario", help=_scenario_help())
    w.add_argument("--out", required=True, help="output directory (rows.jsonl, sweep.json, table.txt, figures); a rerun resumes")
    w.add_argument("--mu0", default=None, help="friction of every cup: START:STOP:COUNT or a,b,c")
    w.add_argument("--param", action="append", help="NAME=START:STOP:COUNT, e.g. x.cup1=0.0:0.25:6 (names: jaxwaiter.studies.params)")
    w.add_argument("--zip", action="store_true", help="pair the axes element by element instead of the Cartesian product")
    w.add_argument("--N", type=int, default=None, help="override the number of intervals")
    w.add_argument("--contact-model", choices=("coupled", "paper"), default=None,
                   help="override [ocp] contact_model: coupled (default) or paper")
    w.add_argument("--chunk-size", type=int, default=64, help="cases per compiled batch (written to disk after each); lanes with --batching pool")
    w.add_argument("--batching", choices=("vmap", "map", "loop", "pool"), default=None,
                   help="how cases are batched (default: vmap on accelerators, loop on one CPU); pool: --chunk-size lanes, "
                        "each taking the next case as soon as its own stops")
    w.add_argument("--method", choices=("ip", "al"), default="ip", help="interior point (default) or augmented Lagrangian")
    w.add_argument("--max-iterations", type=int, default=200, help="interior-point iteration limit")
    w.add_argument("--max-outer", type=int, default=40, help="augmented-Lagrangian outer iteration limit (--method al)")
    w.add_argument("--no-plots", dest="plots", action="store_false", help="skip the PNG figures")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    w.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="solve the chunks on a Ray cluster (jaxwaiter[cluster]): local, auto, HOST:PORT or ray://HOST:PORT")
    w.set_defaults(func=_cmd_sweep)
    _add_identify_parser(sub)
    _add_slosh_parser(sub)
    w = sub.add_parser("verify", help="replay a solution in MuJoCo with free cups; write verify.json and slip plots")
    w.add_argument("solution", help="solution.json written by `jaxwaiter solve` (or its directory)")
    w.add_argument("--sweep", action="append", default=[], help="AXIS=START:STOP:COUNT or AXIS=V1,V2 (mu, scale, mass, dx, dy); repeat for a grid")
    w.add_argument("--backend", choices=("cpu", "mjx"), default="cpu", help="C MuJoCo rollout (default) or MJX")
    w.add_argument("--out", default=None, help="output directory (default: the solution's)")
    w.add_argument("--record-every", type=int, default=1, help="keep every n-th simulation step for the metrics")
    w.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    w.add_argument("--max-slip", type=float, default=1.0, help="verdict: largest slip of a held cup (mm)")
    w.add_argument("--max-tilt", type=float, default=1.0, help="verdict: largest tilt of a held cup (deg)")
    w.add_argument("--max-twist", type=float, default=1.0, help="verdict: largest twist of a held cup (deg)")
    w.add_argument("--check", action="store_true", help="exit with status 1 unless the cups hold in every case")
    w.add_argument("--rigid-arm", action="store_true",
                   help="replay on the rigid arm even where the scenario has a [compliance] table (default there: the flexible arm)")
    w.set_defaults(func=_cmd_verify)
    _add_animate_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script: exit 2 with a one-line message for bad input; a
    closed stdout (``jaxwaiter show paper --json | head -1``) ends quietly with 141 (SIGPIPE)."""
    from . import progress
    from .errors import JaxwaiterError

    args = build_parser().parse_args(argv)
    quiet_before = progress.is_quiet()  # a command's --quiet holds for that command only
    try:
        rc = args.func(args)
        sys.stdout.flush()  # a closed pipe shows here, inside the handler, not at interpreter exit
        return rc
    except JaxwaiterError as exc:
        message = " ".join(line.strip() for line in str(exc).splitlines() if line.strip())
        print(f"jaxwaiter: error: {message}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader went away: point stdout at devnull so that the flush at exit cannot fail again
        # (https://docs.python.org/3/library/signal.html#note-on-sigpipe)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    finally:
        progress.configure(quiet=quiet_before)


def _add_slosh_parser(sub) -> None:
    p = sub.add_parser("slosh", help="sloshing check of a solution: mechanical model and SPH over filling heights")
    p.add_argument("solution", help="solution.json written by `jaxwaiter solve` (or its directory)")
    p.add_argument("--fill", default="0.020:0.060:9", help="filling heights (m): a:b:n or a,b,c")
    p.add_argument("--vibration", default=None, help="F,A: also run with A m/s^2 at F Hz on all three axes (paper: 5,2)")
    p.add_argument("--cup", type=int, default=None, help="index of the filled cup (default: the last one, the paper's cup 2)")
    p.add_argument("--dx", type=float, default=0.004, help="SPH particle spacing (m)")
    p.add_argument("--t-after", type=float, default=0.3, help="simulated time after the stop (s)")
    p.add_argument("--model-only", action="store_true", help="mechanical model only (no SPH)")
    p.add_argument("--out", default=None, help="output directory (default: the solution's directory)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=_cmd_slosh)


def _cmd_slosh(args) -> int:
    from .io import read_solution
    from .liquid.study import parse_fill
    from .liquid.workflow import H_CUP, slosh_check

    try:
        fills = parse_fill(args.fill)
    except ValueError:
        fills = []
    if not fills or any(not (0.0 < h < H_CUP) for h in fills):
        print(f"jaxwaiter: error: --fill = {args.fill!r} is invalid: heights in (0, {H_CUP}) m as a:b:n or a,b,c", file=sys.stderr)
        return 2
    vib = None
    if args.vibration:
        try:
            vib = tuple(float(v) for v in args.vibration.split(","))
            ok = len(vib) == 2 and vib[0] > 0 and vib[1] >= 0
        except ValueError:
            ok = False
        if not ok:
            print(f"jaxwaiter: error: --vibration = {args.vibration!r} is invalid: F,A with F > 0 Hz, A >= 0 m/s^2", file=sys.stderr)
            return 2
    scen, sol = read_solution(args.solution)
    ci = scen.n_cups - 1 if args.cup is None else args.cup
    if not 0 <= ci < scen.n_cups:
        print(f"jaxwaiter: error: --cup = {args.cup} is invalid: 0 <= index < {scen.n_cups}", file=sys.stderr)
        return 2
    out = args.out or (args.solution if os.path.isdir(args.solution) else os.path.dirname(args.solution) or ".")
    from . import progress

    what = "sloshing model" if args.model_only else f"sloshing model and SPH of {len(fills)} fillings"
    with progress.phase(what):
        result = slosh_check(scen, sol, fills, ci, out, solution_file=args.solution, dx=args.dx, t_after=args.t_after,
                             vibration=vib, model_only=args.model_only, plots=not args.no_plots)
    print(f"{scen.name}: t_e {result['t_e']:.4f} s, cup {result['cup']} (paper cup: 46/72 mm, 88 mm high)")
    print(f"{'fill mm':>8} {'model rim max mm':>17} {'at t s':>7} {'spills':>7}")
    for label, rows in (("", result["model"]), ("  (with vibration)", result.get("model_vibration", []))):
        for m in rows:
            print(f"{m['fill'] * 1e3:8.1f} {m['rim_max'] * 1e3:17.1f} {m['t_rim_max']:7.3f} {('yes' if m['spills'] else 'no'):>7}{label}")
    for name, c in result.get("sph", {}).items():
        print(f"SPH {name}: dx {args.dx * 1e3:.1f} mm, {c['steps']} steps in {c['wall_s_incl_compile']:.1f} s; "
              f"h_crit in ({c['h_crit_bracket'][0]}, {c['h_crit_bracket'][1]}]")
        if not c.get("sound", True):
            print(f"jaxwaiter: warning: SPH {name} failed its neighbour-list check (skin or list overflow): "
                  "its spill figures are not results", file=sys.stderr)
        for f in c["fills"]:
            ts = f"{f['first_spill_time']:.3f} s" if f["first_spill_time"] is not None else "-"
            print(f"  fill {f['fill'] * 1e3:5.1f} mm: {f['n_spilled']:5d} of {f['n_fluid']} particles spilled, first at {ts}")
    print(f"wrote {os.path.join(out, 'slosh.json')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
