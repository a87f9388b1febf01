"""The ``jaxwaiter identify`` pipeline as functions: data file -> base parameters -> model file.

``identify_file`` reads a CSV (``data.read_csv``), computes derivatives by filtering when the
file has no qd_/qdd_ columns, identifies the base parameters of the robot's regressor by
weighted least squares, fits a physically consistent standard parameter set to the same data
(``modelfile.consistent_parameters``), writes it as MJCF plus a JSON report, loads the file
back (jaxwaiter's loader and C MuJoCo's mj_inverse) and checks that it reproduces the fit,
and measures torque predictions on data not fitted (a second file, or cross-validation over
time blocks) against the nominal model. ``failures`` in the report lists every way the model
file falls short (``jaxwaiter identify --check`` exits 1 on any). ``simulate_file`` writes a synthetic data
file to try it on.
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from ..errors import field_error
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
    mujoco_torques,
    robot_with_parameters,
    write_mjcf,
)
from .regressor import map_states, stacked_regressor, standard_parameters
from .simulate import _torques, perturbed_robot, simulate_measurements


def _derivatives(meas, cutoff_hz: float) -> Derivatives:
    if meas.qd is not None:
        return Derivatives(time=meas.time, q=meas.q, qd=meas.qd, qdd=meas.qdd, tau=meas.tau, filtered=False)
    return filtered_derivatives(meas.time, meas.q, meas.tau, cutoff_hz=cutoff_hz)


RESIDUAL_TOLERANCE = 1.05
"""Largest ratio of the model file's torque residual RMS to the base estimate's, per joint."""


def _rms(x) -> np.ndarray:
    return np.sqrt(np.mean(np.asarray(x) ** 2, axis=0))


def _per_joint(robot: Robot, x) -> dict[str, float]:
    return dict(zip(robot.joint_names, np.asarray(x, float).tolist()))


def _subset(data: Derivatives, rows) -> Derivatives:
    return Derivatives(time=np.asarray(data.time)[rows], q=data.q[rows], qd=data.qd[rows], qdd=data.qdd[rows],
                       tau=data.tau[rows], filtered=data.filtered)


def cross_validation(robot: Robot, base, data: Derivatives, W, folds: int) -> dict[str, Any]:
    """Torque prediction RMS per joint on held-out data: the samples cut into ``folds``
    contiguous time blocks; each block predicted by the base estimate and by the consistent
    parameters fitted to the other blocks, and by the nominal model."""
    S = np.shape(data.q)[0]
    edges = np.linspace(0, S, folds + 1).astype(int)
    p_nom = np.asarray(standard_parameters(robot))
    err = {"base": np.zeros_like(data.tau), "model": np.zeros_like(data.tau)}
    for k in range(folds):
        test = np.zeros(S, bool)
        test[edges[k] : edges[k + 1]] = True
        ident = identify(robot, base, _subset(data, ~test), regressor=W[~test])
        cons = consistent_parameters(robot, base, ident.values, root_information=ident.root_information)
        err["base"][test] = ident.predict(W[test]) - data.tau[test]
        err["model"][test] = W[test] @ cons.p - data.tau[test]
    return {
        "source": f"cross-validation: {folds} contiguous time blocks, each predicted by the fit to the others",
        "n_samples": int(S),
        "rms_identified": _per_joint(robot, _rms(err["model"])),
        "rms_base_estimate": _per_joint(robot, _rms(err["base"])),
        "rms_nominal": _per_joint(robot, _rms(W @ p_nom - data.tau)),
    }


def file_validation(robot: Robot, loaded: Robot, ident, path: str, cutoff_hz: float) -> dict[str, Any]:
    """Torque prediction RMS per joint on the data file ``path`` (not used in the fit): the
    model file's robot ``loaded``, the base estimate and the nominal model."""
    data = _derivatives(read_csv(path, robot.joint_names), cutoff_hz)
    W = np.asarray(stacked_regressor(robot, data.q, data.qd, data.qdd))
    return {
        "source": os.path.abspath(path),
        "n_samples": int(np.shape(data.q)[0]),
        "rms_identified": _per_joint(robot, _rms(map_states(_torques, loaded, data.q, data.qd, data.qdd) - data.tau)),
        "rms_base_estimate": _per_joint(robot, _rms(ident.predict(W) - data.tau)),
        "rms_nominal": _per_joint(robot, _rms(map_states(_torques, robot, data.q, data.qd, data.qdd) - data.tau)),
    }


def _failures(rep: dict[str, Any]) -> list[str]:
    """What makes ``--check`` fail: the reasons the model file does not reproduce the data."""
    out = []
    fit = rep["fit"]
    if not fit["converged"]:
        out.append(f"the consistent fit did not converge in {fit['newton_steps']} Newton steps (decrement {fit['newton_decrement']:.3g})")
    if fit["chi2_increase"] > fit["chi2_limit"]:
        out.append(
            f"physical consistency costs chi2 {fit['chi2_increase']:.4g} over the base estimate's, above the "
            f"{fit['chi2_limit']:.4g} that noise explains ({rep['base_rank']} base parameters, expected <= {rep['base_rank']})"
        )
    for j, v in fit["residual_ratio"].items():
        if v > RESIDUAL_TOLERANCE:
            out.append(
                f"joint {j}: the model file's torque residual RMS {fit['residual_rms_model'][j]:.4g} N m is {v:.3g} x the base "
                f"estimate's {fit['residual_rms_base'][j]:.4g} (noise sigma {rep['joint_noise_sigma'][j]:.4g})"
            )
    rl = rep.get("reload")
    if rl is not None and rl["mujoco_max_torque_difference"] > 1e-6 * max(1.0, rl["max_abs_torque"]):
        out.append(f"the model file compiled by MuJoCo differs from the fit by {rl['mujoco_max_torque_difference']:.3g} N m (mj_inverse)")
    val = rep.get("validation")
    if val is not None:
        for j, v in val["rms_identified"].items():
            if v > val["rms_nominal"][j]:
                out.append(f"joint {j}: on held-out data the identified model predicts worse than the nominal one "
                           f"(RMS {v:.4g} vs {val['rms_nominal'][j]:.4g} N m)")
    return out


def identify_file(
    data_path: str, robot: Robot, out_path: str, *, cutoff_hz: float = 10.0, n_states: int = 200,
    validate: str | None = None, folds: int = 5,
) -> dict[str, Any]:
    """Identify ``robot`` from the CSV ``data_path``; write the model ``out_path`` (MJCF) and
    ``<out_path without extension>.json`` (report). ``validate``: a second data file, not
    fitted, to measure torque predictions on; without it, ``folds``-fold cross-validation over
    time blocks (0: none). Returns the report dict (also 'robot': the loaded identified Robot,
    'identification'); 'failures' lists why the model file does not reproduce the data."""
    if folds < 0 or folds == 1:
        raise field_error("folds", folds, "0 (no cross-validation) or an integer >= 2")
    meas = read_csv(data_path, robot.joint_names)
    data = _derivatives(meas, cutoff_hz)
    if validate is not None:
        read_csv(validate, robot.joint_names)  # bad input before the work
    base = base_parameters(robot, n_states=n_states)
    W = np.asarray(stacked_regressor(robot, data.q, data.qd, data.qdd))
    ident = identify(robot, base, data, regressor=W)
    cons = consistent_parameters(robot, base, ident.values, root_information=ident.root_information)
    res_model = _rms(W @ cons.p - data.tau)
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
        "joint_noise_sigma": _per_joint(robot, ident.sigma),
        "residual_rms": _per_joint(robot, ident.residual_rms),
        "consistent": cons.consistent,
        "consistent_mode": cons.mode,
        "consistent_chi2": cons.chi2,
        "consistent_max_base_error": cons.base_error,
        "fit": {
            "converged": cons.converged,
            "newton_steps": cons.iterations,
            "newton_decrement": cons.optimality,
            "chi2_base": ident.chi2_min,
            "chi2_base_expected": int(ident.n_samples * robot.n_joints - base.n_base),
            "chi2_increase": cons.chi2,
            "chi2_increase_expected": int(base.n_base),
            "chi2_limit": cons.chi2_limit,
            "max_base_error_std": cons.base_error,
            "residual_rms_base": _per_joint(robot, ident.residual_rms),
            "residual_rms_model": _per_joint(robot, res_model),
            "residual_ratio": _per_joint(robot, res_model / np.maximum(ident.residual_rms, 1e-300)),
            "residual_to_noise": _per_joint(robot, res_model / ident.sigma),
        },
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
        tau_mj = mujoco_torques(out_path, loaded, data.q, data.qd, data.qdd)
        tau_fit = W @ cons.p
        diff = tau_file - ident.predict(W)
        report["reload"] = {
            **chk,
            "max_torque_difference": float(np.max(np.abs(diff))),
            "rms_torque_difference": _per_joint(robot, _rms(diff)),
            "rms_residual_model_file": _per_joint(robot, _rms(tau_file - data.tau)),
            "mujoco_max_torque_difference": float(np.max(np.abs(tau_mj - tau_fit))),
            "max_abs_torque": float(np.max(np.abs(tau_fit))),
        }
        report["robot"] = loaded
        if validate is not None:
            report["validation"] = file_validation(robot, loaded, ident, validate, cutoff_hz)
    if validate is None and folds:
        report["validation"] = cross_validation(robot, base, data, W, folds)
    report["failures"] = _failures(report) if cons.consistent else ["no physically consistent model was found"]
    report["reproduces_data"] = not report["failures"]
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
