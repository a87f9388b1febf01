"""Scenarios: everything a user states about one waiter-motion task.

A scenario is a TOML file with the tables ``[robot]`` (robot file, EE link, limits), ``[tray]``
(tray frame, usable surface, the tray's rigid body), ``[[cups]]``, ``[start]``, ``[goal]``,
``[ocp]`` and ``[assumptions]``. SI units, radians. A relative path is relative to the folder of
the scenario file. Unknown keys are errors. The format reference, every key with its unit,
frame and default, is docs/scenario.md.
"""

from __future__ import annotations

import json
import os
import tomllib
from importlib import resources
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._pytree import pytree_dataclass, static_field
from .._xla import run_once_options
from ..errors import JaxwaiterError, ScenarioError, field_error
from ..model.cup import Cup, cylinder_inertia, make_cup, stack_cups
from ..model.loader import BUILTIN_ROBOTS, load_robot, resolve_robot_path
from ..model.payload import mount_on_ee
from ..model.robot import LIMIT_FIELDS, Robot
from .compliance import Compliance, compliance_to_dict, parse_compliance
from .obstacles import Obstacles, obstacles_to_dict, parse_obstacles
from .tray import parse_tray

BUILTIN_SCENARIOS = ("paper", "ur5e", "panda", "paper_compliant")
"""Names of the scenarios shipped with the package."""

_TOP_KEYS = {"name", "description", "robot", "tray", "cups", "start", "goal", "ocp", "assumptions", "obstacles", "clearance", "compliance"}
_ROBOT_KEYS = {"file", "ee_link", "tray_offset", "coulomb_eps", "gravity", "limits"}
_CUP_KEYS = {"name", "position", "mass", "footprint_radius", "mu0", "height", "com_height", "inertia"}
_POSE_KEYS = {"q", "position", "cardan", "q_guess"}
_OCP_KEYS = {"N", "k", "contact_model"}


@pytree_dataclass
class Scenario:
    """A waiter-motion task: robot, cups, start and goal, discretisation.

    Numbers are leaves (traced under jit / vmap / grad); the structure (joint count, cup
    count, N, names) is static."""

    robot: Robot
    """The arm with its limits and the tray frame."""
    cups: Cup
    """The k cups, stacked (fields with a leading axis k)."""
    q0: Any
    """[n] start joint values (rad)."""
    qe: Any
    """[n] goal joint values (rad)."""
    k: Any
    """[] weight of the jerk term in the objective."""
    tray_extent: Any
    """[4] usable tray surface (x_min, x_max, y_min, y_max) in frame E (m)."""
    slip_twist_coupling: Any = 1.0
    """[] c in [0, 1] of the slip condition |f_t| + c |M_z| / ((2/3) r0) <= mu0 f_z
    (``dynamics.contact.contact_margins``): the number behind ``contact_model``, 1 "coupled"
    (the default), 0 "paper" (the paper's separate slip and twist conditions)."""
    obstacles: Any = None
    """The static obstacles and the clearance they demand (``scenario.obstacles.Obstacles``), or
    None: no clearance rows."""
    compliance: Any = None
    """Flexible joints between motors and links (``scenario.compliance.Compliance``, the
    ``[compliance]`` table), or None: a rigid arm. Read by ``solver.compliant``."""
    N: int = static_field(default=150)
    """Number of shooting intervals."""
    cup_names: tuple = static_field(default=())
    """Name of each cup."""
    name: str = static_field(default="scenario")
    """Scenario name."""
    source: str = static_field(default="")
    """Path of the scenario file."""
    assumptions: tuple = static_field(default=())
    """(field, reason) pairs for every assumed number."""
    path_following: bool = static_field(default=False)
    """Solve along the straight joint-space line q0 -> qe (time-optimal path following, the
    paper's baseline) instead of point to point."""

    @property
    def n_cups(self) -> int:
        """Number of cups k."""
        return len(self.cup_names)

    @property
    def contact_model(self) -> str:
        """Name of the contact model ("coupled" or "paper"; ``dynamics.contact.CONTACT_MODELS``)."""
        from ..dynamics.contact import contact_model_name

        return contact_model_name(self.slip_twist_coupling)
    def replace(self, **changes: Any) -> "Scenario":
        """A copy with the given fields changed, e.g. ``scen.replace(N=60)`` or
        ``scen.replace(path_following=True, contact_model="paper")`` (a contact model by name sets
        ``slip_twist_coupling``).

        Concrete values are checked (a ``ScenarioError`` names the field, the value and what is
        valid) and numbers become float64 arrays, so that a changed number never changes the
        compiled program; JAX tracers (inside jit / vmap / grad) pass through unchecked. To
        change named physical parameters (friction, cup positions, limits) under a transform,
        ``jaxwaiter.with_params`` is the traceable route."""
        return replace_scenario(self, changes)


def _is_tracer(value: Any) -> bool:
    import jax

    return isinstance(value, jax.core.Tracer)


def _checked_change(scen: Scenario, field: str, value: Any) -> Any:
    """One field of ``Scenario.replace``: checked and converted where it is concrete."""
    n = scen.robot.n_joints
    if field == "N":
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 2:
            raise field_error("N", value, "an integer >= 2 (the number of shooting intervals)")
        return int(value)
    if field == "path_following":
        if not isinstance(value, (bool, np.bool_)):
            raise field_error("path_following", value, "True or False")
        return bool(value)
    if field in ("name", "source"):
        if not isinstance(value, str):
            raise field_error(field, value, "a string")
        return value
    if field in ("cup_names", "assumptions"):
        return tuple(value)
    if field == "robot":
        if not isinstance(value, Robot):
            raise field_error("robot", type(value).__name__, "a jaxwaiter Robot (jaxwaiter.load_robot)")
        return value
    if field == "cups":
        if not isinstance(value, Cup):
            raise field_error("cups", type(value).__name__, "a jaxwaiter Cup stack (jaxwaiter.model.cup.stack_cups)")
        return value
    if field == "obstacles":
        if value is not None and not isinstance(value, Obstacles):
            raise field_error("obstacles", type(value).__name__, "None or a jaxwaiter Obstacles (jaxwaiter.scenario.obstacles)")
        return value
    if field == "compliance":
        if value is not None and not isinstance(value, Compliance):
            raise field_error("compliance", type(value).__name__, "None or a jaxwaiter Compliance (jaxwaiter.scenario.compliance)")
        return value
    if _is_tracer(value):
        return value
    if field in ("q0", "qe"):
        return jnp.asarray(_vector(value, field, (n,)))
    if field == "tray_extent":
        ext = _vector(value, field, (4,))
        if not (ext[0] < ext[1] and ext[2] < ext[3]):
            raise field_error(field, value, "(x_min, x_max, y_min, y_max) with x_min < x_max and y_min < y_max (m)")
        return jnp.asarray(ext)
    if field == "k":
        k = _vector(value, field, ())
        if k < 0:
            raise field_error(field, value, "a number >= 0 (weight of the jerk term)")
        return jnp.asarray(float(k))  # a weakly typed float64 scalar, as load_scenario makes it
    if field == "slip_twist_coupling":
        c = _vector(value, field, ())
        if not 0.0 <= c <= 1.0:
            raise field_error(field, value, "a number in [0, 1] (0: the paper's separate slip and twist conditions, "
                              "1: conservative coupling)")
        return jnp.asarray(float(c))
    raise AssertionError(field)  # every field of Scenario is handled above


def replace_scenario(scen: Scenario, changes: dict) -> Scenario:
    """``scen`` with ``changes`` applied and checked (``Scenario.replace``)."""
    import dataclasses

    valid = [f.name for f in dataclasses.fields(Scenario)] + ["contact_model"]
    if "contact_model" in changes:  # the named model stands for its coupling number
        from ..dynamics.contact import contact_model_coupling

        changes = dict(changes)
        changes["slip_twist_coupling"] = contact_model_coupling(changes.pop("contact_model"), "Scenario.replace(contact_model=...)")
    for field in changes:
        if field not in valid:
            raise field_error(f"Scenario.replace({field}=...)", changes[field], f"an unknown field; valid fields: {valid}")
    # the robot first: q0 / qe are checked against its joint count
    order = sorted(changes, key=lambda f: f not in ("robot", "cups"))
    new = scen
    for field in order:
        new = dataclasses.replace(new, **{field: _checked_change(new, field, changes[field])})
    n, k = new.robot.n_joints, len(new.cup_names)
    for field in ("q0", "qe"):
        shape = tuple(np.shape(getattr(new, field)))
        if shape != (n,):
            raise field_error(field, shape, f"shape ({n},) for the robot's {n} joints (change q0 and qe with the robot)")
    k_cups = int(np.shape(new.cups.mass)[0]) if np.ndim(new.cups.mass) else 1
    if k_cups != k:
        raise field_error("cup_names", new.cup_names, f"one name per cup: {k_cups} cups (change cup_names with cups)")
    return new


def builtin_scenario_path(name: str) -> str:
    """Path of a scenario shipped with the package."""
    return str(resources.files("jaxwaiter") / "data" / "scenarios" / f"{name}.toml")


def robot_file_path(path: str, base_dir: str) -> str:
    """``[robot] file`` as a path: absolute as given, relative from the scenario's folder
    ``base_dir`` only (never from the current directory)."""
    full = path if os.path.isabs(path) else os.path.normpath(os.path.join(base_dir, path))
    if not os.path.isfile(full):
        raise field_error(
            "robot.file", path,
            f"a built-in robot {BUILTIN_ROBOTS} or an existing MJCF/URDF file; a relative path is relative to the "
            f"scenario's folder ({full} does not exist)",
        )
    return full


def _check_keys(table: dict, valid: set, where: str) -> None:
    for key in table:
        if key not in valid:
            raise field_error(f"{where}{key}", table[key], f"an unknown key; valid keys here: {sorted(valid)}")


def _vector(value: Any, field: str, shape: tuple) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise field_error(field, value, f"numbers of shape {shape}") from None
    if arr.shape != shape:
        raise field_error(field, value, f"an array of shape {shape}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) and not field.startswith("robot.limits"):
        raise field_error(field, value, "finite numbers")
    return arr


def _positive(value: Any, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise field_error(field, value, "a positive number")
    if not np.isfinite(value) or value <= 0:
        raise field_error(field, value, "a positive number (> 0)")
    return float(value)


def _resolve_pose(robot: Robot, table: dict, field: str, q_default) -> np.ndarray:
    from ..dynamics.spatial import cardan_to_matrix
    from .ik import inverse_kinematics

    _check_keys(table, _POSE_KEYS, f"{field}.")
    n = robot.n_joints
    if "q" in table:
        if "position" in table or "cardan" in table:
            raise field_error(field, table, "either q, or position and cardan, not both")
        return _vector(table["q"], f"{field}.q", (n,))
    if "position" not in table or "cardan" not in table:
        raise field_error(field, table, "a table with q [n], or with position [3] and cardan [3]")
    pos = _vector(table["position"], f"{field}.position", (3,))
    cardan = _vector(table["cardan"], f"{field}.cardan", (3,))
    guess = _vector(table["q_guess"], f"{field}.q_guess", (n,)) if "q_guess" in table else np.asarray(q_default)
    res = inverse_kinematics(robot, jnp.asarray(pos), cardan_to_matrix(jnp.asarray(cardan)), jnp.asarray(guess))
    if float(res.position_error) > 1e-8 or float(res.rotation_error) > 1e-8:
        raise field_error(
            f"{field}.position/cardan",
            (pos.tolist(), cardan.tolist()),
            f"a tray pose the robot reaches inside its joint limits; inverse kinematics from q_guess "
            f"{np.round(guess, 4).tolist()} stopped {float(res.position_error):.3g} m and "
            f"{float(res.rotation_error):.3g} rad away (give another q_guess or joint values q)",
        )
    return np.asarray(res.q)


def _build_cups(raw: list, field: str = "cups") -> tuple[list[Cup], list[str]]:
    cups, names = [], []
    if not isinstance(raw, list):
        raise field_error(field, raw, "an array of tables [[cups]]")
    for i, c in enumerate(raw):
        where = f"cups[{i}]"
        if not isinstance(c, dict):
            raise field_error(where, c, "a table")
        _check_keys(c, _CUP_KEYS, where + ".")
        for req in ("position", "mass", "footprint_radius", "mu0"):
            if req not in c:
                raise field_error(f"{where}.{req}", None, "a required field of every cup")
        name = str(c.get("name", f"cup{i + 1}"))
        if name in names:
            raise field_error(f"{where}.name", name, "a name not used by another cup")
        pos = _vector(c["position"], f"{where}.position", (2,))
        mass = _positive(c["mass"], f"{where}.mass")
        r0 = _positive(c["footprint_radius"], f"{where}.footprint_radius")
        mu0 = _positive(c["mu0"], f"{where}.mu0")
        height = _positive(c["height"], f"{where}.height") if "height" in c else None
        com_h = _positive(c["com_height"], f"{where}.com_height") if "com_height" in c else None
        if height is None and (com_h is None or "inertia" not in c):
            raise field_error(f"{where}.height", None, "a positive height, or both com_height and inertia")
        if height is not None and com_h is not None and com_h > height:
            raise field_error(f"{where}.com_height", com_h, f"a height inside the cup (<= height {height})")
        inertia = None
        if "inertia" in c:
            arr = np.asarray(c["inertia"], dtype=float)
            if arr.shape == (3,):
                arr = np.diag(arr)
            if arr.shape != (3, 3):
                raise field_error(f"{where}.inertia", c["inertia"], "[ixx, iyy, izz] or a 3x3 matrix")
            if not np.allclose(arr, arr.T) or np.min(np.linalg.eigvalsh(arr)) < 0:
                raise field_error(f"{where}.inertia", c["inertia"], "a symmetric positive semidefinite matrix")
            inertia = arr
        else:
            inertia = cylinder_inertia(mass, r0, height)
        cups.append(make_cup(pos, mass, r0, mu0, height=height, com_height=com_h, inertia=inertia))
        names.append(name)
    return cups, names


LIMIT_CHECKS = ("qd_max", "qdd_max", "qddd_max", "tau_max")
"""Joint limits that must be positive."""


def _limit_checks(robot: Robot, names: tuple, xp) -> list:
    checks = []
    for key in LIMIT_CHECKS:
        lim = xp.asarray(getattr(robot, key))
        checks.append((lambda j, key=key: f"limits.{key}[{j}] ({names[j]})", lim, lim > 0, lambda j: "a positive limit"))
    return checks


def _cup_checks(cups: Cup, extent, names: tuple, xp) -> list:
    pos, r0, ext = xp.asarray(cups.position), xp.asarray(cups.footprint_radius), xp.asarray(extent)
    checks = []
    for f in ("mass", "footprint_radius", "mu0", "com_height"):
        v = xp.asarray(getattr(cups, f))
        checks.append((lambda i, f=f: f"cups[{i}].{f} ({names[i]})", v, xp.isfinite(v) & (v > 0), lambda i: "a positive number (> 0)"))
    inside = (pos[:, 0] - r0 >= ext[0]) & (pos[:, 0] + r0 <= ext[1]) & (pos[:, 1] - r0 >= ext[2]) & (pos[:, 1] + r0 <= ext[3])
    where = lambda i: f"cups[{i}].position ({names[i]})"  # noqa: E731
    checks.append((where, pos, inside, lambda i: (
        f"a footprint (radius {float(r0[i])} m) inside the tray extent {np.asarray(ext).tolist()} (x_min, x_max, y_min, y_max)")))
    k = len(names)
    if k > 1:
        # cup j overlaps an earlier cup i < j: centre distance below the two radii
        dist = xp.sqrt(xp.sum((pos[:, None, :] - pos[None, :, :]) ** 2, axis=-1))
        rsum = r0[:, None] + r0[None, :]
        overlap = (xp.arange(k)[:, None] < xp.arange(k)[None, :]) & (dist < rsum)

        def apart(j):
            i = int(np.where(np.asarray(overlap)[:, j])[0][0])
            return f"a footprint not overlapping {names[i]} (centre distance {float(dist[i, j]):.4f} m < {float(rsum[i, j]):.4f} m)"

        checks.append((where, pos, ~xp.any(overlap, axis=0), apart))
    return checks


def value_checks(scen: Scenario) -> list:
    """The loader's checks of the numbers a study may change (``studies.params``), computed on
    numpy arrays, or with ``jax.numpy`` where a number is traced (jit / vmap): a list of
    (field(i), values, ok, valid(i)), ``ok`` a bool array over the cups or joints, ``field`` and
    ``valid`` giving the name and the valid range of element i (for concrete numbers). Cups:
    mass, footprint_radius, mu0, com_height > 0; every footprint inside the tray extent; no two
    footprints overlap. Joints: qd_max, qdd_max, qddd_max, tau_max > 0."""
    import jax

    traced = any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(scen))
    xp = jnp if traced else np
    checks = _limit_checks(scen.robot, scen.robot.joint_names, xp)
    if scen.n_cups:
        checks += _cup_checks(scen.cups, scen.tray_extent, scen.cup_names, xp)
    return checks


def scenario_valid(scen: Scenario):
    """[] bool: every ``value_checks`` check holds (traceable: a per-case mask under vmap)."""
    return jnp.all(jnp.stack([jnp.all(ok) for _, _, ok, _ in value_checks(scen)]))


def check_values(scen: Scenario) -> None:
    """Raise a ``ScenarioError`` naming the first field of ``scen`` that fails ``value_checks``,
    its value and what is valid (concrete numbers only)."""
    _raise_first(value_checks(scen))


def _raise_first(checks: list) -> None:
    for field, values, ok, valid in checks:
        bad = np.where(~np.asarray(ok))[0]
        if bad.size:
            i = int(bad[0])
            value = np.asarray(values)[i]
            raise field_error(field(i), float(value) if value.ndim == 0 else value.tolist(), valid(i))


def scenario_from_dict(data: dict, base_dir: str = ".", source: str = "", check_static: bool = True) -> Scenario:
    """Build and validate a ``Scenario`` from a parsed scenario table (format: docs/scenario.md)."""
    _check_keys(data, _TOP_KEYS, "")
    rob = data.get("robot")
    if not isinstance(rob, dict) or "file" not in rob:
        raise field_error("robot.file", None, "a built-in robot name or an MJCF/URDF path")
    _check_keys(rob, _ROBOT_KEYS, "robot.")
    rfile = rob["file"]
    if not isinstance(rfile, str) or not rfile:
        raise field_error("robot.file", rfile, f"a built-in robot name {BUILTIN_ROBOTS} or an MJCF/URDF path")
    if rfile not in BUILTIN_ROBOTS:
        rfile = robot_file_path(rfile, base_dir)
    if not isinstance(rob.get("coulomb_eps", 0.01), (int, float)):
        raise field_error("robot.coulomb_eps", rob["coulomb_eps"], "a positive number (rad/s)")
    tray = parse_tray(data.get("tray", {}), rob.get("tray_offset"))
    robot = load_robot(
        resolve_robot_path(rfile),
        ee_link=rob.get("ee_link"),
        tray_offset=tray.surface_pose,
        coulomb_eps=_positive(rob.get("coulomb_eps", 0.01), "robot.coulomb_eps"),
        gravity=_vector(rob.get("gravity", [0.0, 0.0, -9.81]), "robot.gravity", (3,)),
    )
    robot = mount_on_ee(robot, tray.mass, tray.com, tray.inertia)
    n = robot.n_joints
    limits = rob.get("limits", {})
    if not isinstance(limits, dict):
        raise field_error("robot.limits", limits, "a table of per-joint limit arrays")
    _check_keys(limits, set(LIMIT_FIELDS), "robot.limits.")
    robot = robot.with_limits(**{k: _vector(v, f"robot.limits.{k}", (n,)) for k, v in limits.items()})
    lim = robot.limits()
    _raise_first(_limit_checks(robot, robot.joint_names, np))
    if np.any(lim["q_min"] >= lim["q_max"]):
        j = int(np.where(lim["q_min"] >= lim["q_max"])[0][0])
        raise field_error(f"limits.q_min[{j}]", float(lim["q_min"][j]), f"below q_max[{j}] = {lim['q_max'][j]}")

    extent = tray.extent

    cups, names = _build_cups(data.get("cups", []))
    if cups:
        _raise_first(_cup_checks(stack_cups(cups), extent, tuple(names), np))

    if "start" not in data or "goal" not in data:
        raise field_error("start" if "start" not in data else "goal", None, "a table with q, or position and cardan")
    q0 = _resolve_pose(robot, data["start"], "start", np.zeros(n))
    qe = _resolve_pose(robot, data["goal"], "goal", q0)
    for field, q in (("start.q", q0), ("goal.q", qe)):
        out = np.where((q < lim["q_min"]) | (q > lim["q_max"]))[0]
        if out.size:
            j = int(out[0])
            raise field_error(
                f"{field}[{j}] ({robot.joint_names[j]})",
                float(q[j]),
                f"a value inside the joint limits [{lim['q_min'][j]:.6g}, {lim['q_max'][j]:.6g}] rad",
            )

    ocp = data.get("ocp", {})
    if isinstance(ocp, dict) and "slip_twist_coupling" in ocp:
        raise field_error("ocp.slip_twist_coupling", ocp["slip_twist_coupling"],
                          'a key replaced by ocp.contact_model = "coupled" (coupling 1) or "paper" (coupling 0)')
    _check_keys(ocp, _OCP_KEYS, "ocp.")
    N = ocp.get("N", 150)
    if isinstance(N, bool) or not isinstance(N, int) or N < 2:
        raise field_error("ocp.N", N, "an integer >= 2 (the paper uses 150)")
    k = ocp.get("k", 1e-6)
    if isinstance(k, bool) or not isinstance(k, (int, float)) or k < 0:
        raise field_error("ocp.k", k, "a number >= 0 (the paper uses 1e-6; 0 is pure time-optimal)")

    from ..dynamics.contact import DEFAULT_CONTACT_MODEL, contact_model_coupling

    coupling = contact_model_coupling(ocp.get("contact_model", DEFAULT_CONTACT_MODEL), "ocp.contact_model")

    assumptions = data.get("assumptions", {})
    if not isinstance(assumptions, dict):
        raise field_error("assumptions", assumptions, "a table of field = reason strings")

    scen = Scenario(
        robot=robot,
        cups=stack_cups(cups),
        q0=jnp.asarray(q0),
        qe=jnp.asarray(qe),
        k=jnp.asarray(float(k)),
        tray_extent=jnp.asarray(extent),
        slip_twist_coupling=jnp.asarray(float(coupling)),
        N=N,
        cup_names=tuple(names),
        name=str(data.get("name", os.path.splitext(os.path.basename(source))[0] if source else "scenario")),
        source=source,
        assumptions=tuple((str(a), str(b)) for a, b in assumptions.items()),
        obstacles=parse_obstacles(data.get("obstacles", []), data.get("clearance", {}), n),
        compliance=parse_compliance(data.get("compliance"), n),
    )
    if check_static and scen.n_cups:
        check_static_margins(scen)
    if check_static and scen.obstacles is not None:
        check_static_clearance(scen)
    return scen


def check_static_clearance(scenario: Scenario) -> None:
    """Raise if the robot, the tray or a cup is closer to an obstacle than the clearance margin
    at the start or the goal."""
    from ..dynamics.clearance import body_obstacle_distances, clearance_names

    names = clearance_names(scenario)
    margin = float(scenario.obstacles.margin)
    for where, q in (("start", scenario.q0), ("goal", scenario.qe)):
        d = np.asarray(body_obstacle_distances(scenario, jnp.asarray(q))).ravel()
        i = int(np.argmin(d))
        if d[i] < margin:
            raise field_error(
                f"{where} ({names[i]})", np.asarray(q).round(6).tolist(),
                f"a configuration at least clearance.margin = {margin} m from every obstacle; the distance is "
                f"{d[i]:.4f} m (move the {where} or the obstacle)",
            )


def static_margins(scenario: Scenario, q) -> dict[str, np.ndarray]:
    """The four contact margins [k] of every cup at rest at joint values q."""
    return {key: v[0] for key, v in _rest_margins(scenario, [q]).items()}


def _rest_margins(scenario: Scenario, qs) -> dict[str, np.ndarray]:
    """``static_margins`` [len(qs), k] at several joint configurations, in one compiled program
    (evaluated op by op, the Newton-Euler pass would dispatch about 80 small programs)."""
    opts = run_once_options()  # evaluated once: the quickest compile (0.4 s)
    key = tuple(sorted(opts.items()))
    if key not in _REST_PROGRAMS:
        _REST_PROGRAMS[key] = jax.jit(_rest_margins_of, compiler_options=opts)
    m = _REST_PROGRAMS[key](scenario, jnp.asarray(np.asarray(qs, dtype=float)))
    return {key: np.asarray(getattr(m, key)) for key in ("lift", "slip", "tip", "twist")}


_REST_PROGRAMS: dict = {}
"""``_rest_margins``' compiled function per set of compiler options."""


def _rest_margins_of(scenario: Scenario, qs):
    from ..dynamics.contact import margins_at

    z = jnp.zeros(qs.shape[1], qs.dtype)
    return jax.vmap(lambda q: margins_at(scenario.robot, scenario.cups, q, z, z,
                                         slip_twist_coupling=scenario.slip_twist_coupling))(qs)


def check_static_margins(scenario: Scenario) -> None:
    """Raise if a cup already lifts, slips, tips or twists at rest at the start or goal."""
    margins = _rest_margins(scenario, [scenario.q0, scenario.qe])
    for j, (where, q) in enumerate((("start", scenario.q0), ("goal", scenario.qe))):
        for cond, vals in margins.items():
            for i, v in enumerate(vals[j]):
                if v > 0:
                    raise field_error(
                        f"{where} (cup {scenario.cup_names[i]})",
                        np.asarray(q).round(6).tolist(),
                        f"a configuration where every cup rests; the {cond} margin at rest is "
                        f"{v:+.4f} > 0 (tilt the tray less, or raise mu0 / footprint_radius)",
                    )


def toml_error_line(text: str, exc: tomllib.TOMLDecodeError) -> tuple[int, str]:
    """(line, message) of a TOML syntax error, the line being where the faulty statement starts.

    tomllib reports where it stopped reading, which for an unclosed array or string is lines
    after the mistake. The statement at fault is the first one after the longest run of leading
    lines that still parses."""
    lines = text.splitlines(keepends=True)
    good = 0
    for k in range(1, len(lines) + 1):
        try:
            tomllib.loads("".join(lines[:k]))
        except tomllib.TOMLDecodeError:
            continue
        good = k
    line = good + 1
    while line <= len(lines) and (not lines[line - 1].strip() or lines[line - 1].lstrip().startswith("#")):
        line += 1
    msg = str(exc)
    stopped = msg.rfind(" (at line ")
    reason = msg[:stopped] if stopped >= 0 else msg
    where = msg[stopped + 2:-1] if stopped >= 0 else ""
    if where and not where.startswith(f"at line {line},"):
        reason += f" (the parser stopped {where})"
    return min(line, max(len(lines), 1)), reason


def load_scenario(path_or_name: str, *, check_static: bool = True) -> Scenario:
    """Load a scenario: a built-in name (``'paper'``) or a TOML file path.

    Errors name the file: ``scenario file PATH: line L: ...`` for TOML syntax, ``scenario file
    PATH: FIELD = VALUE is invalid: ...`` for content."""
    if path_or_name in BUILTIN_SCENARIOS:
        path = builtin_scenario_path(path_or_name)
    else:
        path = path_or_name
        if not os.path.isfile(path):
            raise field_error("scenario", path, f"a scenario TOML file or a built-in name {BUILTIN_SCENARIOS}")
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"scenario file {path}: not a UTF-8 text (TOML) file: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        line, reason = toml_error_line(text, exc)
        raise ScenarioError(f"scenario file {path}: line {line}: not valid TOML: {reason}") from None
    try:
        return scenario_from_dict(data, base_dir=os.path.dirname(os.path.abspath(path)), source=os.path.abspath(path),
                                  check_static=check_static)
    except JaxwaiterError as exc:
        raise type(exc)(f"scenario file {path}: {exc}") from None


def scenario_to_dict(scenario: Scenario) -> dict:
    """Every number the optimisation uses, as plain JSON-ready data (inf written as null)."""

    def clean(x):
        a = np.asarray(x, dtype=float)
        return [None if not np.isfinite(v) else float(v) for v in a.ravel()] if a.ndim else (float(a) if np.isfinite(a) else None)

    def shaped(x):
        a = np.asarray(x, dtype=float)
        flat = clean(a)
        return np.array(flat, dtype=object).reshape(a.shape).tolist() if a.ndim else flat

    r = scenario.robot
    robot = {
        "name": r.name,
        "file": r.source,
        "ee_link": r.ee_link,
        "joint_names": list(r.joint_names),
        "link_names": list(r.link_names),
        "joint_types": list(r.joint_types),
        "joint_axes": [list(a) for a in r.joint_axes],
        "parents": list(r.parents),
    }
    for f in (
        "link_pos link_rot joint_anchor mass com inertia ee_pos ee_rot tray_pos tray_rot "
        "q_min q_max qd_max qdd_max qddd_max tau_max damping coulomb armature coulomb_eps gravity"
    ).split():
        robot[f] = shaped(getattr(r, f))
    cups = []
    for i, nm in enumerate(scenario.cup_names):
        c = {"name": nm}
        for f in ("position", "mass", "com_height", "inertia", "footprint_radius", "mu0"):
            c[f] = shaped(getattr(scenario.cups, f)[i])
        cups.append(c)
    out = {
        "name": scenario.name,
        "source": scenario.source,
        "robot": robot,
        "tray": {"extent": shaped(scenario.tray_extent)},
        "cups": cups,
        "start": {"q": shaped(scenario.q0)},
        "goal": {"q": shaped(scenario.qe)},
        "ocp": {"N": scenario.N, "k": float(scenario.k), "contact_model": scenario.contact_model,
                "slip_twist_coupling": float(scenario.slip_twist_coupling)},
        "assumptions": dict(scenario.assumptions),
    }
    if scenario.obstacles is not None:
        out.update(obstacles_to_dict(scenario.obstacles))
    if scenario.compliance is not None:
        out["compliance"] = compliance_to_dict(scenario.compliance)
    return out


def scenario_json(scenario: Scenario) -> str:
    """``scenario_to_dict`` as indented JSON."""
    return json.dumps(scenario_to_dict(scenario), indent=2)


__all__ = [
    "Scenario",
    "load_scenario",
    "scenario_from_dict",
    "scenario_to_dict",
    "scenario_json",
    "static_margins",
    "check_static_margins",
    "BUILTIN_SCENARIOS",
]
