"""Writing a ``Solution``: solution.json (every array) and feedforward.csv."""

from __future__ import annotations

import csv
import json
import os

import numpy as np

from .errors import JaxwaiterError, ScenarioError, field_error
from .model.loader import BUILTIN_ROBOTS, builtin_robot_path
from .scenario.scenario import BUILTIN_SCENARIOS, builtin_scenario_path, load_scenario, scenario_to_dict
from .solver.status import Status

_ARRAYS = ("time", "q", "qd", "qdd", "u", "tau", "wrench", "node_margins", "jerk_margins", "terminal_residual", "s", "v")


def _clean(x):
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        return float(a) if np.isfinite(a) else None
    return np.where(np.isfinite(a), a, np.nan).tolist()


def portable_path(path: str, start: str, builtins: dict[str, str]) -> str:
    """``path`` as stored in a solution file: a built-in's name, else relative to the folder
    ``start`` where possible (absolute across drives)."""
    if not path:
        return path
    for name, builtin in builtins.items():
        if os.path.abspath(path) == os.path.abspath(builtin):
            return name
    try:
        return os.path.relpath(path, start)
    except ValueError:
        return os.path.abspath(path)


def _builtin_scenarios() -> dict[str, str]:
    return {n: builtin_scenario_path(n) for n in BUILTIN_SCENARIOS}


def solution_to_dict(scenario, sol, out_dir: str | None = None) -> dict:
    """A JSON-ready dict of a solution: scalars, diagnostics and every array. With ``out_dir``
    (the folder of solution.json) the scenario and robot files are stored relative to it (or as
    built-in names), so the folder can move together with the scenario."""
    d = {
        "scenario": scenario.name,
        "status": Status(int(sol.status)).name.lower(),
        "status_code": int(sol.status),
        "message": sol.message,
        "t_e": float(sol.t_e),
        "objective": float(sol.objective),
        "outer_iterations": int(sol.outer_iterations),
        "inner_iterations": int(sol.inner_iterations),
        "solve_time_s": float(sol.solve_time),
        "compile_time_s": float(sol.compile_time),
        "max_violation_nodes": float(sol.max_violation),
        "max_violation_fine_grid": float(sol.max_violation_fine),
        "kkt": float(sol.kkt),
        "contact_model": scenario.contact_model,
        "min_friction": None if sol.min_friction is None else [  # per cup; null: the cup lifts (no mu holds it)
            float(x) if np.isfinite(x) else None for x in np.asarray(sol.min_friction, dtype=float)],
        "rho": float(sol.rho),
        "stationarity": float(sol.stationarity),
        "complementarity": float(sol.complementarity),
        "active_fractions": sol.active_fractions(),
        "joint_names": list(sol.joint_names),
        "cup_names": list(sol.cup_names),
        "constraint_names": list(sol.constraint_names),
        "N": int(scenario.N),
        "path_following": bool(scenario.path_following),
        "scenario_source": scenario.source,
        "scenario_resolved": scenario_to_dict(scenario),
    }
    if out_dir is not None:
        d["scenario_source"] = portable_path(scenario.source, out_dir, _builtin_scenarios())
        d["scenario_resolved"]["source"] = d["scenario_source"]
        d["scenario_resolved"]["robot"]["file"] = portable_path(
            scenario.robot.source, out_dir, {n: builtin_robot_path(n) for n in BUILTIN_ROBOTS})
    for f in _ARRAYS:
        d[f] = _clean(getattr(sol, f))
    d["multipliers"] = {k: _clean(v) for k, v in sol.multipliers._asdict().items()}
    if getattr(sol, "extra_states", None) is not None:  # stage dynamics' states after t_e (e.g. joint deflections)
        d["extra_states"] = _clean(sol.extra_states)
    return d


def write_solution(scenario, sol, out_dir: str) -> dict[str, str]:
    """Write solution.json and feedforward.csv into ``out_dir``."""
    os.makedirs(out_dir, exist_ok=True)
    jpath = os.path.join(out_dir, "solution.json")
    with open(jpath, "w") as fh:
        json.dump(solution_to_dict(scenario, sol, out_dir), fh)
    cpath = os.path.join(out_dir, "feedforward.csv")
    names = sol.joint_names
    with open(cpath, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time"] + [f"q_{n}" for n in names] + [f"qd_{n}" for n in names] + [f"qdd_{n}" for n in names] + [f"tau_{n}" for n in names])
        arr = np.column_stack([np.asarray(sol.time), np.asarray(sol.q), np.asarray(sol.qd), np.asarray(sol.qdd), np.asarray(sol.tau)])
        for row in arr:
            w.writerow([f"{x:.10g}" for x in row])
    return {"json": jpath, "csv": cpath}


def _stored_ocp(ocp: dict, path: str) -> dict:
    """The [ocp] table stored with a solution, completed for files that predate its fields: the
    contact model by name (``contact_model``), else by its coupling number (files that stored only
    ``slip_twist_coupling``), else the paper's separate conditions (files older than both)."""
    from .dynamics.contact import contact_model_coupling, contact_model_name

    ocp = dict(ocp)
    if "contact_model" in ocp:
        coupling = contact_model_coupling(ocp["contact_model"], f"{path}: scenario_resolved.ocp.contact_model")
        if "slip_twist_coupling" in ocp and float(ocp["slip_twist_coupling"]) != coupling:
            raise field_error(f"{path}: scenario_resolved.ocp.slip_twist_coupling", ocp["slip_twist_coupling"],
                              f"{coupling:g}, the coupling of contact_model {ocp['contact_model']!r}")
    else:
        coupling = float(ocp.get("slip_twist_coupling", 0.0))
    return {**ocp, "contact_model": contact_model_name(coupling), "slip_twist_coupling": coupling}


def read_solution(path: str):
    """Read a solution.json written by ``write_solution``: returns ``(scenario, solution)``.

    ``path`` is the file or the directory holding it. The scenario is re-loaded from the file
    it was solved from (``scenario_source``) with the same N and mode, and checked against the
    numbers stored with the solution, so a scenario file edited since the solve is reported
    instead of silently paired with a trajectory it does not belong to. A relative
    ``scenario_source`` is relative to the solution file's folder. Every unreadable file is a
    ``ScenarioError`` naming the file and the place.
    """
    if os.path.isdir(path):
        path = os.path.join(path, "solution.json")
    if not os.path.isfile(path):
        raise field_error("solution", path, "a solution.json written by `jaxwaiter solve` (or its directory)")
    try:
        with open(path, encoding="utf-8") as fh:
            d = json.load(fh)
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"solution file {path}: line {exc.lineno}, column {exc.colno}: not valid JSON "
                            f"(truncated or edited?): {exc.msg}; re-run `jaxwaiter solve`") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"solution file {path}: not a UTF-8 text (JSON) file: {exc}") from None
    if not isinstance(d, dict):
        raise ScenarioError(f"solution file {path}: the top level is a {type(d).__name__}; a solution.json holds one "
                            "JSON object written by `jaxwaiter solve`")
    missing = [k for k in ("scenario_source", "scenario_resolved", "q", "s", "v", "multipliers") if k not in d]
    if missing:
        raise field_error("solution", path, f"a solution.json with the fields {missing} (written by jaxwaiter >= 0.1; re-run the solve)")
    try:
        return _solution_from_dict(d, path)
    except JaxwaiterError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        what = f"the field {exc.args[0]!r} is missing" if isinstance(exc, KeyError) else f"a field has a wrong type or shape ({exc})"
        raise ScenarioError(f"solution file {path}: {what}; re-run `jaxwaiter solve`") from None


def _solution_from_dict(d: dict, path: str):
    """(scenario, solution) of a parsed solution.json at ``path``."""
    import jax.numpy as jnp

    from ._pytree import replace
    from .solver.types import Multipliers
    from .solver.solution import Solution

    src = d["scenario_source"]
    if src not in BUILTIN_SCENARIOS and not os.path.isabs(src):
        src = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(path)), src))
    scen = load_scenario(src, check_static=False)
    stored = dict(d["scenario_resolved"])
    stored["ocp"] = _stored_ocp(stored.get("ocp", {}), path)
    scen = replace(scen, N=int(d["N"]), path_following=bool(d["path_following"]),
                   slip_twist_coupling=jnp.asarray(stored["ocp"]["slip_twist_coupling"]))
    now = scenario_to_dict(scen)
    # the [compliance] table (flexible joints) too, but for the RK4 substeps the solve resolved
    now["compliance"], stored["compliance"] = ({k: v for k, v in t.items() if k != "substeps"} if t is not None else None
                                               for t in (now.get("compliance"), stored.get("compliance")))
    for key in ("cups", "start", "goal", "ocp", "compliance"):
        if now[key] != stored[key]:
            raise field_error(
                "scenario_source", src,
                f"the scenario the solution was computed for; its [{key}] differs from the one stored in {path} (re-run the solve)",
            )

    def arr(x):
        return jnp.asarray(np.asarray(x, dtype=float))

    sol = Solution(
        status=jnp.asarray(int(d["status_code"])),
        t_e=jnp.asarray(float(d["t_e"])),
        **{f: arr(d[f]) for f in _ARRAYS},
        multipliers=Multipliers(**{k: arr(v) for k, v in d["multipliers"].items()}),
        objective=jnp.asarray(float(d["objective"])),
        max_violation=jnp.asarray(float(d["max_violation_nodes"])),
        max_violation_fine=jnp.asarray(float(d["max_violation_fine_grid"])),
        kkt=jnp.asarray(float(d["kkt"])),
        stationarity=jnp.asarray(float(d["stationarity"])),
        complementarity=jnp.asarray(float(d["complementarity"])),
        outer_iterations=jnp.asarray(int(d["outer_iterations"])),
        inner_iterations=jnp.asarray(int(d["inner_iterations"])),
        rho=jnp.asarray(float(d.get("rho", np.nan))),
        min_friction=None if d.get("min_friction") is None else arr([np.inf if x is None else x for x in d["min_friction"]]),
        compile_time=float(d["compile_time_s"]),
        solve_time=float(d["solve_time_s"]),
        constraint_names=tuple(d["constraint_names"]),
        joint_names=tuple(d["joint_names"]),
        cup_names=tuple(d["cup_names"]),
        extra_states=None if d.get("extra_states") is None else arr(d["extra_states"]),
    )
    return scen, sol
