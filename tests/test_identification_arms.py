"""Identification of arms it has not seen: the true arm is a robot file with every body's mass,
centre of mass and inertia perturbed (15-20 %, physically consistent), joint friction and
armature added; its torques come from C MuJoCo's mj_inverse plus noise of 0.5 % of tau_max.
The model file ``jaxwaiter identify`` writes, compiled by MuJoCo, must predict the torques of a
fresh trajectory within 2x the noise and at most 0.2x the nominal model's error."""

import json

import numpy as np
import pytest
from ident_truth import file_arm, true_arm, true_torques

import jaxwaiter as jw
from jaxwaiter.cli import main
from jaxwaiter.identification.data import write_csv
from jaxwaiter.identification.excitation import FourierTrajectory
from jaxwaiter.identification.workflow import identify_file

TOOL_ARM = """<?xml version="1.0"?>
<robot name="tool_arm">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0.01 0.12" rpy="0.1 0 0.2"/><mass value="6"/>
    <inertia ixx="0.05" iyy="0.045" izz="0.02" ixy="0.001" ixz="0" iyz="0.002"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="120" velocity="2.5"/></joint>
  <link name="l2"><inertial><origin xyz="0.2 0 0.02" rpy="0 0.3 0"/><mass value="5"/>
    <inertia ixx="0.01" iyy="0.09" izz="0.09" ixy="0" ixz="0.003" iyz="0"/></inertial></link>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.25" rpy="1.570796327 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="120" velocity="2.5"/></joint>
  <link name="l2_cover"><inertial><origin xyz="0.1 0.03 0"/><mass value="0.8"/>
    <inertia ixx="0.002" iyy="0.003" izz="0.004" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="cover_fixed" type="fixed"><parent link="l2"/><child link="l2_cover"/><origin xyz="0.05 0 0.04" rpy="0 0 0.5"/></joint>
  <link name="l3"><inertial><origin xyz="0.15 0 0" rpy="0 0 0"/><mass value="3"/>
    <inertia ixx="0.005" iyy="0.03" izz="0.03" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.4 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="60" velocity="3"/></joint>
  <link name="l4"><inertial><origin xyz="0 0 0.03"/><mass value="1"/>
    <inertia ixx="0.002" iyy="0.002" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/><origin xyz="0.3 0 0" rpy="0 1.570796327 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="20" velocity="3"/></joint>
  <link name="flange"/>
  <joint name="flange_fixed" type="fixed"><parent link="l4"/><child link="flange"/><origin xyz="0 0 0.08"/></joint>
  <link name="tool"><inertial><origin xyz="0.02 0 0.05" rpy="0.3 0.2 0.1"/><mass value="1.5"/>
    <inertia ixx="0.006" iyy="0.005" izz="0.002" ixy="0.0002" ixz="0" iyz="0"/></inertial></link>
  <joint name="tool_mount" type="fixed"><parent link="flange"/><child link="tool"/><origin xyz="0 0 0.01" rpy="0 0 0.7"/></joint>
</robot>
"""

NOISE = 0.005
"""Torque noise std as a fraction of tau_max."""


def _trajectory(robot, seed, period, harmonics=5):
    """A random rest-to-rest-free multi-sine inside the position and speed limits."""
    rng = np.random.default_rng(seed)
    n = robot.n_joints
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)
    centre = np.where(np.isfinite(lo + hi), 0.5 * (lo + hi), 0.0)
    half = np.minimum(np.where(np.isfinite(hi - lo), 0.5 * (hi - lo), np.pi), 2.0)
    vmax = np.minimum(np.where(np.isfinite(robot.qd_max), robot.qd_max, 2.0), 2.0)
    tr = FourierTrajectory(a=rng.normal(size=(n, harmonics)), b=rng.normal(size=(n, harmonics)), q0=centre, period=period)
    q, qd, _, _ = (np.asarray(x) for x in tr.sample(np.linspace(0, period, 400)))
    k = np.minimum(0.8 * half / np.max(np.abs(q - centre), axis=0), 0.8 * vmax / np.max(np.abs(qd), axis=0))
    return FourierTrajectory(a=tr.a * k[:, None], b=tr.b * k[:, None], q0=centre, period=period)


def _samples(tr, rate):
    t = np.arange(round(tr.period * rate) + 1) / rate
    return [t] + [np.asarray(x) for x in tr.sample(t)[:3]]


def _make_case(tmp_path, name):
    if name == "tool_arm":
        path = str(tmp_path / "tool_arm.urdf")
        with open(path, "w") as fh:
            fh.write(TOOL_ARM)
        robot = jw.load_robot(path, ee_link="tool")
    else:
        robot = jw.load_robot(name)
        path = robot.source
    rng = np.random.default_rng(sum(map(ord, name)))
    model, coulomb = true_arm(path, rng, rel=0.18)
    sigma = NOISE * np.asarray(robot.tau_max)
    files = {}
    for kind, seed, period, rate in (("fit", 1, 8.0, 40.0), ("fresh", 2, 5.0, 40.0)):
        t, q, qd, qdd = _samples(_trajectory(robot, seed, period), rate)
        tau = true_torques(model, coulomb, robot.joint_names, q, qd, qdd)
        noisy = tau + rng.standard_normal(tau.shape) * sigma
        files[kind] = write_csv(str(tmp_path / f"{kind}.csv"), robot.joint_names, t, q, noisy, qd, qdd)
        files[kind + "_states"] = (q, qd, qdd, tau)
    return path, robot, sigma, files


@pytest.mark.parametrize("name", ["rx160", "ur5e", "panda", "tool_arm"])
def test_model_file_predicts_an_unseen_arm(tmp_path, name):
    """Base estimate, consistent fit (converged, chi2 increase within noise, residual within
    5 % of the base estimate's per joint), the written MJCF compiled by C MuJoCo: fresh
    trajectory torques within 2x the noise and at most 0.2x the nominal file's error."""
    path, robot, sigma, files = _make_case(tmp_path, name)
    out = str(tmp_path / "identified.xml")
    rep = identify_file(files["fit"], robot, out, validate=files["fresh"])
    fit = rep["fit"]
    assert fit["converged"] and fit["chi2_increase"] <= fit["chi2_limit"], fit
    assert max(fit["residual_ratio"].values()) <= 1.05, fit["residual_ratio"]
    assert rep["failures"] == [] and rep["reproduces_data"]
    q, qd, qdd, tau_true = files["fresh_states"]
    ident_model, ident_coulomb = file_arm(out)
    nom_model, nom_coulomb = file_arm(path)
    err = np.sqrt(np.mean((true_torques(ident_model, ident_coulomb, robot.joint_names, q, qd, qdd) - tau_true) ** 2, axis=0))
    err_nom = np.sqrt(np.mean((true_torques(nom_model, nom_coulomb, robot.joint_names, q, qd, qdd) - tau_true) ** 2, axis=0))
    print(name, "fresh RMS identified", err, "nominal", err_nom, "sigma", sigma)
    assert np.all(err <= 2.0 * sigma), (err, sigma)
    assert np.all(err <= 0.2 * err_nom), (err, err_nom)
    # the report's validation on the same fresh file says the same (noisy torques: >= noise)
    val = rep["validation"]
    ident_rms = np.array(list(val["rms_identified"].values()))
    assert np.all(ident_rms <= np.sqrt(sigma**2 + err**2) * 1.2)
    assert np.all(ident_rms < np.array(list(val["rms_nominal"].values())))


def test_forced_worse_fit_is_reported_and_check_fails(tmp_path, capsys):
    """Torques no physical arm makes (negative viscous friction on the first joint): the base
    estimate fits them, the consistent model cannot; the report's failures name the chi2 and
    the joint, the CLI warns on stderr and ``--check`` exits 1; cross-validation is reported."""
    path, robot, sigma, files = _make_case(tmp_path, "tool_arm")
    q, qd, qdd, tau = files["fit_states"]
    bad = tau.copy()
    bad[:, 0] -= 40.0 * qd[:, 0]  # fv of joint 1: about -40 N m s/rad
    bad += np.random.default_rng(5).standard_normal(bad.shape) * sigma
    t = np.arange(q.shape[0]) / 40.0
    data = write_csv(str(tmp_path / "bad.csv"), robot.joint_names, t, q, bad, qd, qdd)
    out = str(tmp_path / "bad_model.xml")
    argv = ["identify", data, "--robot", path, "--ee-link", "tool", "--out", out, "--folds", "3"]
    assert main(argv + ["--check"]) == 1
    cap = capsys.readouterr()
    assert "does NOT reproduce the data" in cap.err and "chi2" in cap.err and "joint j1" in cap.err
    with open(str(tmp_path / "bad_model.json")) as fh:
        rep = json.load(fh)
    assert not rep["reproduces_data"] and rep["fit"]["chi2_increase"] > rep["fit"]["chi2_limit"]
    assert rep["fit"]["residual_ratio"]["j1"] > 1.05
    assert rep["validation"]["source"].startswith("cross-validation: 3")
