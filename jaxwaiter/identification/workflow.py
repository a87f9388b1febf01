"""The ``jaxwaiter identify`` pipeline as functions: data file -> base parameters -> model file.

``identify_file`` reads a CSV (``data.read_csv``), computes derivatives by filtering when the
file has no qd_/qdd_ columns, identifies the base parameters of the robot's regressor by
weighted least squares, projects them onto a physically consistent standard parameter set
closest to the nominal model, writes it as MJCF plus a JSON report, loads the file back and
checks that it reproduces the identified torques. ``simulate_file`` writes a synthetic data
file to try it on.
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from ..model.loader import load_robot
from ..model.robot import Robot
from .base import base_parameters
from .data import DataError, read_csv, write_csv
from .estimate import Derivatives, filtered_derivatives, identify
from .excitation import optimise_excitation
from .modelfile import (
    check_model_file,
    consistent_parameters,
    model_header,
    robot_with_parameters,
    write_mjcf,
)
from .regressor import map_states, stacked_regressor, standard_parameters
from .simulate import _torques, perturbed_robot, simulate_measurements


def _derivatives(meas, cutoff_hz: float) -> Derivatives:
    if meas.qd is not None:
        return Derivatives(time=meas.time, q=meas.q, qd=meas.qd, qdd=meas.qdd, tau=meas.tau, filtered=False)
    return filtered_derivatives(meas.time, meas.q, meas.tau, cutoff_hz=cutoff_hz)


def identify_file(data_path: str, robot: Robot, out_path: str, *, cutoff_hz: float = 10.0, n_states: int = 200) -> dict[str, Any]:
    """Identify ``robot`` from the CSV ``data_path``; write the model ``out_path`` (MJCF) and
    ``<out_path without extension>.json`` (report). Returns the report dict (also 'robot':
    the loaded identified Robot, 'identification', 'consistent')."""
    meas = read_csv(data_path, robot.joint_names)
    data = _derivatives(meas, cutoff_hz)
    base = base_parameters(robot, n_states=n_states)
    ident = identify(robot, base, data)
    cons = consistent_parameters(robot, base, ident.values, information=ident.information)
    report: dict[str, Any] = {
        "data": os.path.abspath(data_path),
        "nominal_robot": robot.source or robot.name,
        "derivatives": f"filtered (Butterworth 4, {cutoff_hz:g} Hz, zero phase)" if data.filtered else "from the file",
        "n_samples": ident.n_samples,
        "cond_base_regressor": ident.cond,
        "base_rank": base.n_base,
        "rank_tolerance": base.tolerance,
        "base_names": list(base.names),
        "base_values": ident.values.tolist(),
        "base_std": ident.std.tolist(),
        "joint_noise_sigma": dict(zip(robot.joint_names, ident.sigma.tolist())),
        "residual_rms": dict(zip(robot.joint_names, ident.residual_rms.tolist())),
        "consistent": cons.consistent,
        "consistent_mode": cons.mode,
        "consistent_chi2": cons.chi2,
        "consistent_max_base_error": cons.base_error,
        "pseudo_inertia_min_eig": dict(zip(robot.link_names, cons.min_eig.tolist())),
        "standard_parameters": cons.p.tolist(),
    }
    stem = os.path.splitext(out_path)[0]
    report_path = stem + ".json"
    report["model_file"] = os.path.abspath(out_path) if cons.consistent else None
    if cons.consistent:
        ident_robot = robot_with_parameters(robot, cons.p)
        write_mjcf(ident_robot, out_path, model_header(robot, base, ident.values, ident.std, os.path.abspath(data_path)))
        chk = check_model_file(out_path, ident_robot, cons.p)
        loaded = chk.pop("robot")
        tau_file = map_states(_torques, loaded, data.q, data.qd, data.qdd)
        tau_base = ident.predict(np.asarray(stacked_regressor(robot, data.q, data.qd, data.qdd)))
        diff = tau_file - tau_base
        report["reload"] = {
            **chk,
            "max_torque_difference": float(np.max(np.abs(diff))),
            "rms_torque_difference": dict(zip(robot.joint_names, np.sqrt(np.mean(diff**2, axis=0)).tolist())),
            "rms_residual_model_file": dict(zip(robot.joint_names, np.sqrt(np.mean((tau_file - data.tau) ** 2, axis=0)).tolist())),
        }
        report["robot"] = loaded
    os.makedirs(os.path.dirname(os.path.abspath(report_path)), exist_ok=True)
    with open(report_path, "w") as fh:
        json.dump({k: v for k, v in report.items() if k != "robot"}, fh, indent=1)
    report["report_file"] = report_path
    report["identification"] = ident
    return report


def simulate_file(
    out_csv: str,
    robot: Robot,
    *,
    perturbation: float = 0.1,
    noise: float = 0.005,
    q_noise: float = 0.0,
    rate_hz: float = 100.0,
    period: float = 10.0,
    steps: int = 100,
    derivatives: bool = True,
    seed: int = 0,
) -> dict[str, Any]:
    """Write synthetic identification data for ``robot``: a ``perturbation``-perturbed true
    model along an optimised exciting trajectory (``steps`` optimiser steps), torque noise
    ``noise`` * tau_max per joint (or 1 N m where tau_max is infinite). Also writes
    ``<csv stem>.truth.json`` with the true base parameters. Returns a summary dict."""
    if not noise >= 0:
        raise DataError(f"noise = {noise!r} is invalid: a fraction of tau_max >= 0")
    base = base_parameters(robot)
    exc = optimise_excitation(robot, base, period=period, steps=steps, seed=seed, n_samples=60)
    true = perturbed_robot(robot, perturbation, seed=seed + 1)
    tau_max = np.asarray(robot.tau_max)
    sig = noise * np.where(np.isfinite(tau_max), tau_max, 1.0)
    meas = simulate_measurements(true, exc.trajectory, rate_hz=rate_hz, tau_noise=sig, q_noise=q_noise, seed=seed + 2)
    write_csv(out_csv, robot.joint_names, meas.time, meas.q, meas.tau, *((meas.qd, meas.qdd) if derivatives else ()))
    truth = {
        "base_names": list(base.names),
        "base_values": base.base_values(standard_parameters(true)).tolist(),
        "tau_noise_sigma": dict(zip(robot.joint_names, sig.tolist())),
        "cond_base_regressor": exc.cond_final,
        "cond_initial": exc.cond_initial,
        "limit_use": exc.limit_use,
    }
    truth_path = os.path.splitext(out_csv)[0] + ".truth.json"
    with open(truth_path, "w") as fh:
        json.dump(truth, fh, indent=1)
    return {"csv": out_csv, "truth": truth_path, "samples": int(meas.time.size), **truth}


def load_for_identification(robot: str, ee_link: str | None = None, coulomb_eps: float = 0.01) -> Robot:
    """The nominal robot (built-in name or file) as ``jaxwaiter identify`` loads it."""
    return load_robot(robot, ee_link=ee_link, coulomb_eps=coulomb_eps)


__all__ = ["DataError", "identify_file", "load_for_identification", "simulate_file"]
