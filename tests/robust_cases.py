"""Seeded random perturbations of a built-in scenario for the robustness test: cup masses,
centre-of-mass heights, footprint positions, friction down to mu0 = 0.02, and speed,
acceleration and torque limits scaled down to just above the load the motion needs at rest.

Every case is a ``with_params`` dictionary of the named parameters (``jaxwaiter.studies.params``),
so all cases of one scenario share one compiled solver."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxwaiter.problem import start_state, torques_and_wrenches
from jaxwaiter.scenario.scenario import scenario_valid
from jaxwaiter.solver.integrator import quintic_controls, rollout
from jaxwaiter.studies.params import with_params


def static_torque_ratio(scen) -> float:
    """Largest |tau| / tau_max over the joints and the nodes of the quintic path q0 -> qe held at
    rest (gravity, the cups and the robot's friction at zero speed): a torque-limit scale below
    this makes the slowest motion along that path infeasible."""
    v = quintic_controls(scen)
    s = rollout(start_state(scen), jnp.ones(()), v, scen.N)
    n = scen.robot.n_joints
    zero = jnp.zeros(n)
    tau = jax.vmap(lambda q: torques_and_wrenches(scen, q, zero, zero)[0])(s[:, :n])
    return float(jnp.max(jnp.abs(tau) / scen.robot.tau_max[None, :]))


def make_cases(scen, n_cases: int, seed: int) -> list[dict]:
    """``n_cases`` parameter dictionaries for ``with_params(scen, .)`` from the seed ``seed``.

    Per cup: mass x U(0.5, 2), centre-of-mass height x U(0.6, 2) (tall cups tip earlier),
    footprint moved by up to +-3 cm (resampled until every footprint lies on the tray and no two
    overlap), mu0 log-uniform in [0.05, 0.9]. Per case: speed and acceleration limit scales
    U(0.3, 1); the torque-limit scale sets the static load at U(0.5, 0.99) of the limit (in a
    quarter of the cases at U(0.95, 0.99)). A quarter of the cases use mu0 in [0.02, 0.05]."""
    rng = np.random.default_rng(seed)
    base_pos = np.asarray(scen.cups.position, dtype=float)
    base_h = np.asarray(scen.cups.com_height, dtype=float)
    base_m = np.asarray(scen.cups.mass, dtype=float)
    cases = []
    for i in range(n_cases):
        hard = i % 4
        p = {}
        for c, name in enumerate(scen.cup_names):
            p[f"mass.{name}"] = base_m[c] * rng.uniform(0.5, 2.0)
            p[f"com_height.{name}"] = base_h[c] * rng.uniform(0.6, 2.0)
            p[f"mu0.{name}"] = float(np.exp(rng.uniform(np.log(0.02 if hard == 1 else 0.05), np.log(0.05 if hard == 1 else 0.9))))
        for _ in range(100):
            pos = base_pos + rng.uniform(-0.03, 0.03, base_pos.shape)
            trial = dict(p, **{f"position.{name}": pos[c] for c, name in enumerate(scen.cup_names)})
            try:
                sc = with_params(scen, trial)
            except Exception:  # a footprint off the tray or two overlapping: resample
                continue
            if bool(scenario_valid(sc)):
                p = trial
                break
        p["qd_max_scale"] = rng.uniform(0.3, 1.0)
        p["qdd_max_scale"] = rng.uniform(0.3, 1.0)
        # the static load of the perturbed cups (heavier cups load the joints more)
        load = static_torque_ratio(with_params(scen, p))
        frac = rng.uniform(0.95, 0.99) if hard == 2 else rng.uniform(0.5, 0.99)
        p["tau_max_scale"] = load / frac
        cases.append({k: np.asarray(val, dtype=float) for k, val in p.items()})
    return cases
