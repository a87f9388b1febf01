"""Named scenario parameters: ``with_params(scenario, {"mu0": 0.4, "x.cup1": 0.2})``.

A study (sweep, sensitivity, design) varies a few numbers of a scenario and keeps its
structure. This module names those numbers and writes them into a scenario, as a pure JAX
function, so the values may be traced (vmap over a batch, grad with respect to them).

Names (a cup-specific name ends in ``.<cup name>``, a joint-specific one in ``.<joint name>``):

  mu0, mu0.<cup>                       [] static friction coefficient (-)
  mass, mass.<cup>                     [] cup mass (kg); the inertia scales with it (same shape, denser)
  com_height, com_height.<cup>         [] height of the centre of mass above the footprint (m)
  footprint_radius, footprint_radius.<cup>   [] r0 (m)
  position.<cup>                       [2] footprint centre on the tray, frame E (m)
  x.<cup>, y.<cup>                     [] one coordinate of it (m)
  qd_max_scale, qdd_max_scale, qddd_max_scale, tau_max_scale
                                       [] factor on that limit of every joint (-)
  qd_max.<joint>, qdd_max.<joint>, qddd_max.<joint>, tau_max.<joint>
                                       [] that limit of one joint (rad/s, rad/s^2, rad/s^3, N m)

A name without a suffix sets every cup at once.
"""

from __future__ import annotations

from typing import Any, Mapping

import jax
import jax.numpy as jnp

from .._pytree import replace
from ..errors import field_error
from ..scenario.scenario import Scenario, check_values

CUP_SCALARS = ("mu0", "mass", "com_height", "footprint_radius")
LIMITS = ("qd_max", "qdd_max", "qddd_max", "tau_max")


def parameter_names(scen: Scenario) -> list[str]:
    """Every valid parameter name for this scenario."""
    names = []
    for f in CUP_SCALARS:
        names.append(f)
        names += [f"{f}.{c}" for c in scen.cup_names]
    for c in scen.cup_names:
        names += [f"position.{c}", f"x.{c}", f"y.{c}"]
    names += [f"{lim}_scale" for lim in LIMITS]
    for lim in LIMITS:
        names += [f"{lim}.{j}" for j in scen.robot.joint_names]
    return names


def parameter_shape(name: str) -> tuple:
    """Shape of one value of parameter ``name`` ([2] for a position, [] otherwise)."""
    return (2,) if name.startswith("position.") else ()


def check_names(scen: Scenario, names) -> None:
    """Raise a ``ScenarioError`` naming the first unknown parameter and the valid ones."""
    valid = parameter_names(scen)
    for nm in names:
        if nm not in valid:
            raise field_error("parameter", nm, f"one of {valid}")


def _cup_index(scen: Scenario, cup: str) -> int:
    return scen.cup_names.index(cup)


def with_params(scen: Scenario, params: Mapping[str, Any]) -> Scenario:
    """A copy of ``scen`` with the named parameters set (module doc). Traceable: the values may
    be JAX tracers; the names are static.

    The result passes the scenario loader's checks (``scenario.value_checks``: every footprint
    inside the tray, no overlapping cups, positive masses, friction, heights and limits): with
    concrete values a failing one raises a ``ScenarioError`` naming the field and the value;
    with traced values nothing can be raised, and ``scenario.scenario_valid`` of the result is
    the [] bool to test (``sweep`` reports a failing case as status ``invalid``)."""
    check_names(scen, params)
    cups, robot = scen.cups, scen.robot
    k = scen.n_cups
    for name, value in params.items():
        value = jnp.asarray(value, dtype=jnp.float64)
        if value.shape != parameter_shape(name):
            raise field_error(f"parameter {name}", list(value.shape), f"a value of shape {parameter_shape(name)}")
        base, _, target = name.partition(".")
        if base in CUP_SCALARS:
            sel = jnp.arange(k) == _cup_index(scen, target) if target else jnp.ones(k, bool)
            old = getattr(cups, base)
            new = jnp.where(sel, value, old)
            if base == "mass":
                ratio = new / old
                cups = replace(cups, inertia=cups.inertia * ratio[:, None, None])
            cups = replace(cups, **{base: new})
        elif base in ("position", "x", "y"):
            i = _cup_index(scen, target)
            pos = cups.position
            pos = pos.at[i].set(value) if base == "position" else pos.at[i, 0 if base == "x" else 1].set(value)
            cups = replace(cups, position=pos)
        elif base.endswith("_scale"):
            lim = base[: -len("_scale")]
            robot = replace(robot, **{lim: getattr(robot, lim) * value})
        else:  # a joint limit
            j = robot.joint_names.index(target)
            robot = replace(robot, **{base: getattr(robot, base).at[j].set(value)})
    out = replace(scen, cups=cups, robot=robot)
    if not any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(out)):
        check_values(out)
    return out


def get_params(scen: Scenario, names) -> dict[str, Any]:
    """The current values of the named parameters (the inverse of ``with_params``)."""
    check_names(scen, names)
    out = {}
    for name in names:
        base, _, target = name.partition(".")
        if base in CUP_SCALARS:
            vals = getattr(scen.cups, base)
            out[name] = vals[_cup_index(scen, target)] if target else vals[0]
        elif base in ("position", "x", "y"):
            p = scen.cups.position[_cup_index(scen, target)]
            out[name] = p if base == "position" else p[0 if base == "x" else 1]
        elif base.endswith("_scale"):
            out[name] = jnp.ones(())
        else:
            out[name] = getattr(scen.robot, base)[scen.robot.joint_names.index(target)]
    return out


__all__ = ["check_names", "get_params", "parameter_names", "parameter_shape", "with_params"]
