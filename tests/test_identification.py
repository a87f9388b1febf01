"""Identification: regressor, base parameters, excitation, least squares, model file, CLI.

References: the JAX inverse dynamics (``inverse_dynamics``, which builds spatial inertias from
mass, COM and inertia, a different route from the regressor's linear parametrisation), C
MuJoCo's mj_inverse, the closed-form base parameters of a planar 2R arm, and synthetic data of
a known perturbed model (closed loop).
"""

import json

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco_oracle import dof_indices, qpos_indices, robot_model

import jaxwaiter as jw
from dataclasses import replace
from jaxwaiter.cli import main
from jaxwaiter.errors import JaxwaiterError, ModelError
from jaxwaiter.identification.base import base_from_regressor, base_parameters
from jaxwaiter.identification.data import DataError, read_csv, write_csv
from jaxwaiter.identification.estimate import (
    Derivatives,
    filtered_derivatives,
    identify,
)
from jaxwaiter.identification.excitation import (
    FourierTrajectory,
    limit_use,
    optimise_excitation,
)
from jaxwaiter.identification.modelfile import (
    check_model_file,
    consistent_parameters,
    robot_with_parameters,
    write_mjcf,
)
from jaxwaiter.identification.regressor import (
    map_states,
    parameter_names,
    random_states,
    stacked_regressor,
    standard_parameters,
)
from jaxwaiter.identification.simulate import perturbed_robot, simulate_measurements

L1 = 0.7

PLANAR_2R = """<mujoco model="planar2r">
  <option gravity="{g}"/>
  <worldbody>
    <body name="l1">
      <joint name="j1" type="hinge" axis="0 0 1" damping="0.5" frictionloss="1.0" armature="0.02"/>
      <inertial pos="0.3 0.02 0.01" mass="3.0" fullinertia="0.05 0.12 0.13 0.001 0.002 0.003"/>
      <body name="l2" pos="{l1} 0 0">
        <joint name="j2" type="hinge" axis="0 0 1" damping="0.3" frictionloss="0.6" armature="0.01"/>
        <inertial pos="0.25 -0.01 0.02" mass="2.0" fullinertia="0.02 0.06 0.07 0.001 0.0005 0.002"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

ARM_3R = """<mujoco model="arm3r">
  <compiler autolimits="true"/>
  <custom>
    <numeric name="jaxwaiter_qd_max" data="2.5 2.5 3.0"/>
    <numeric name="jaxwaiter_qdd_max" data="12 12 15"/>
    <numeric name="jaxwaiter_qddd_max" data="150 150 200"/>
  </custom>
  <worldbody>
    <body name="link_1" pos="0 0 0.4">
      <joint name="joint_1" axis="0 0 1" range="-2.5 2.5" actuatorfrcrange="-120 120" damping="2" frictionloss="3" armature="0.3"/>
      <inertial pos="0.02 0.01 -0.05" mass="8" fullinertia="0.12 0.11 0.08 0.002 0.003 0.001"/>
      <body name="link_2" pos="0.1 0 0">
        <joint name="joint_2" axis="0 1 0" range="-1.8 1.8" actuatorfrcrange="-120 120" damping="2" frictionloss="3" armature="0.3"/>
        <inertial pos="0.01 0.05 0.25" mass="6" fullinertia="0.25 0.24 0.03 0.001 0.002 0.004"/>
        <body name="link_3" pos="0 0 0.5">
          <joint name="joint_3" axis="0 1 0" range="-2.2 2.2" actuatorfrcrange="-60 60" damping="1" frictionloss="1.5" armature="0.1"/>
          <inertial pos="0.01 -0.02 0.2" mass="3" fullinertia="0.06 0.055 0.01 0.001 0.001 0.002"/>
          <body name="tool" pos="0 0 0.45">
            <inertial pos="0.03 0 0.02" mass="1.0" diaginertia="0.004 0.005 0.006"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _text(path):
    with open(path) as fh:
        return fh.read()


def _json(path):
    with open(path) as fh:
        return json.load(fh)


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


@pytest.fixture(scope="module")
def arm3(tmp_path_factory):
    path = _write(tmp_path_factory.mktemp("arm3"), "arm3r.xml", ARM_3R)
    return path, jw.load_robot(path)


@pytest.fixture(scope="module")
def arm3_excitation(arm3):
    """An optimised exciting trajectory of the 3R arm (shared by several tests)."""
    _, robot = arm3
    base = base_parameters(robot, n_states=150)
    return base, optimise_excitation(robot, base, harmonics=5, period=8.0, n_samples=60, steps=50, seed=3)


_ID = jax.jit(jax.vmap(jw.inverse_dynamics, in_axes=(None, 0, 0, 0)))


def _id_batch(robot, q, qd, qdd):
    """inverse_dynamics at [S, n] states (chunked: one compile per robot)."""
    return map_states(_ID, robot, q, qd, qdd)


# --- regressor ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["rx160"])
def test_regressor_times_parameters_equals_inverse_dynamics(name):
    """Theta(q, qd, qdd) p_nominal = inverse_dynamics (rigid bodies, armature, viscous and
    smooth Coulomb friction) at random states; the tray body lumped into the last link."""
    robot = jw.load_robot(name)
    robot = replace(robot, armature=robot.armature + 0.05, damping=robot.damping + 0.4, coulomb=robot.coulomb + 0.7)
    q, qd, qdd = random_states(robot, 12, seed=5)
    W = np.asarray(stacked_regressor(robot, q, qd, qdd))
    assert W.shape == (12, robot.n_joints, 13 * robot.n_joints)
    tau = _id_batch(robot, q, qd, qdd)
    p = np.asarray(standard_parameters(robot))
    assert np.max(np.abs(W @ p - tau)) <= 1e-10 * max(1.0, np.max(np.abs(tau)))
    # another parameter vector: a perturbed robot through the same regressor
    other = perturbed_robot(robot, 0.3, seed=1)
    assert np.max(np.abs(W @ np.asarray(standard_parameters(other)) - _id_batch(other, q, qd, qdd))) <= 1e-10 * max(1.0, np.max(np.abs(tau)))
    names = parameter_names(robot)
    assert len(names) == W.shape[2] and len(set(names)) == len(names)
    assert names[:3] == [f"m_{robot.link_names[0]}", f"mx_{robot.link_names[0]}", f"my_{robot.link_names[0]}"]
    assert names[12] == f"ia_{robot.joint_names[0]}"


def test_regressor_matches_mj_inverse():
    """Theta p against C MuJoCo's mj_inverse (MuJoCo has no smooth Coulomb torque: it is zero
    on both sides; damping and armature on every joint)."""
    robot = jw.load_robot("rx160")
    model = robot_model(robot.source, robot.ee_link)
    dofs = dof_indices(model, robot)
    arm, damp = np.linspace(0.05, 0.6, 6), np.linspace(0.3, 4.0, 6)
    model.dof_armature[dofs], model.dof_damping[dofs] = arm, damp
    robot = replace(robot, armature=jnp.asarray(arm), damping=jnp.asarray(damp), coulomb=jnp.zeros(6))
    q, qd, qdd = random_states(robot, 6, seed=9)
    W = np.asarray(stacked_regressor(robot, q, qd, qdd))
    p = np.asarray(standard_parameters(robot))
    for k in range(6):
        d = mujoco.MjData(model)
        d.qpos[:] = model.qpos0
        d.qpos[qpos_indices(model, robot)] = q[k]
        d.qvel[dofs], d.qacc[dofs] = qd[k], qdd[k]
        mujoco.mj_inverse(model, d)
        ref = d.qfrc_inverse[dofs]
        assert np.max(np.abs(W[k] @ p - ref)) <= 1e-8 * max(1.0, np.max(np.abs(ref)))


# --- base parameters ---------------------------------------------------------------------


def _planar_closed_form(gravity_in_plane: bool):
    """Rows of the closed-form base parameters of the planar 2R arm (26 standard parameters)."""
    P = 26
    rows = []

    def row(**c):
        r = np.zeros(P)
        for k, v in c.items():
            r[int(k[1:])] = v
        return r

    # indices: block j: m 0, mx 1, my 2, mz 3, ixx 4, ixy 5, ixz 6, iyy 7, iyz 8, izz 9, fv 10, fc 11, ia 12
    rows.append(row(i9=1.0, i12=1.0, i13=L1**2))  # ZZ1R = izz1 + ia1 + m2 l1^2
    if gravity_in_plane:
        rows.append(row(i1=1.0, i13=L1))  # MX1R = mx1 + m2 l1
        rows.append(row(i2=1.0))  # MY1R = my1
    rows += [row(i22=1.0), row(i14=1.0), row(i15=1.0), row(i25=1.0)]  # ZZ2, MX2, MY2, IA2
    rows += [row(i10=1.0), row(i11=1.0), row(i23=1.0), row(i24=1.0)]  # fv1, fc1, fv2, fc2
    return np.array(rows)


@pytest.mark.parametrize("gravity,count", [("0 -9.81 0", 11), ("0 0 -9.81", 9)])
def test_planar_2r_base_parameters_closed_form(tmp_path, gravity, count):
    """Rank = the analytic count (11 with gravity in the plane, 9 along the axes), the base
    combinations span the closed-form ones (ZZ1R = izz1 + ia1 + m2 l1^2, MX1R = mx1 + m2 l1, ...),
    and on fresh states every dropped column is the stated combination of the kept ones."""
    g = [float(x) for x in gravity.split()]
    robot = jw.load_robot(_write(tmp_path, "p2r.xml", PLANAR_2R.format(g=gravity, l1=L1)), gravity=g)
    base = base_parameters(robot, n_states=100, seed=1)
    assert base.n_base == count
    assert base.gap > 1e6  # the rank decision is far from the tolerance
    Ka = _planar_closed_form(gravity == "0 -9.81 0")
    assert np.linalg.matrix_rank(Ka) == count
    assert np.linalg.matrix_rank(np.vstack([base.K, Ka]), tol=1e-9) == count
    q, qd, qdd = random_states(robot, 40, seed=77)
    W = np.asarray(stacked_regressor(robot, q, qd, qdd)).reshape(-1, 26)
    Wb = base.base_regressor(W)
    dep = list(base.dependent)
    beta = base.K[:, dep]
    assert np.max(np.abs(W[:, dep] - Wb @ beta)) <= 1e-10 * np.max(np.abs(W))
    p = np.random.default_rng(0).normal(size=26)
    assert np.max(np.abs(W @ p - Wb @ base.base_values(p))) <= 1e-10 * np.max(np.abs(W @ p))
    assert any("izz_l1" in nm and "ia_j1" in nm and "m_l2" in nm for nm in base.names), base.names


def test_rx160_base_parameters_are_a_basis():
    """Base regressor of the RX160 stand-in: full column rank on fresh states and W p = W_b K p
    for any p; the column-space dimension equals the rank of the full regressor."""
    robot = jw.load_robot("rx160")
    base = base_parameters(robot, n_states=150, seed=2)
    q, qd, qdd = random_states(robot, 80, seed=8)
    W = np.asarray(stacked_regressor(robot, q, qd, qdd)).reshape(-1, 78)
    sv = np.linalg.svd(W, compute_uv=False)
    assert int(np.sum(sv > 1e-9 * sv[0])) == base.n_base
    Wb = base.base_regressor(W)
    assert np.linalg.matrix_rank(Wb) == base.n_base
    p = np.asarray(standard_parameters(robot))
    assert np.max(np.abs(W @ p - Wb @ base.base_values(p))) <= 1e-9 * np.max(np.abs(W @ p))
    assert len(base.names) == base.n_base and base.n_base < 78


# --- excitation --------------------------------------------------------------------------


def test_excitation_reduces_condition_within_limits_rest_to_rest(arm3, arm3_excitation):
    """The optimised Fourier trajectory has a much smaller cond(W_b) than its random start,
    meets position / speed / acceleration / jerk / torque limits on a dense independent grid
    (torques from inverse_dynamics) and starts and ends at rest at the same position."""
    _, robot = arm3
    base, res = arm3_excitation
    assert res.cond_final < 0.5 * res.cond_initial, (res.cond_initial, res.cond_final)
    tr = res.trajectory
    t = np.sort(np.random.default_rng(4).uniform(0, tr.period, 3001))
    q, qd, qdd, qddd = (np.asarray(x) for x in tr.sample(t))
    lim = robot.limits()
    assert np.all(q >= lim["q_min"]) and np.all(q <= lim["q_max"])
    assert np.all(np.abs(qd) <= lim["qd_max"])
    assert np.all(np.abs(qdd) <= lim["qdd_max"])
    assert np.all(np.abs(qddd) <= lim["qddd_max"])
    assert np.all(np.abs(_id_batch(robot, q, qd, qdd)) <= lim["tau_max"])
    # the condition number on this denser, different grid (numpy's cond of the base regressor)
    Wb = base.base_regressor(stacked_regressor(robot, q[::5], qd[::5], qdd[::5])).reshape(-1, base.n_base)
    assert np.linalg.cond(Wb) < 0.6 * res.cond_initial
    ends = [np.asarray(x) for x in tr.sample(np.array([0.0, tr.period]))]
    assert np.max(np.abs(ends[1])) <= 1e-12 and np.max(np.abs(ends[2])) <= 1e-10  # qd, qdd = 0
    assert np.max(np.abs(ends[0][0] - ends[0][1])) <= 1e-12
    assert max(res.limit_use.values()) <= 1.0
    assert res.limit_use["tau"] > 0.3 or res.limit_use["q"] > 0.3  # it does use the workspace


def test_excitation_bad_input(arm3):
    _, robot = arm3
    base = base_parameters(robot, n_states=60)
    with pytest.raises(JaxwaiterError, match=r"harmonics = 2 is invalid: an integer >= 3"):
        optimise_excitation(robot, base, harmonics=2, steps=0)
    with pytest.raises(JaxwaiterError, match=r"q_center = .* is invalid: an array of shape \(3,\)"):
        optimise_excitation(robot, base, q_center=[0.0, 0.0], steps=0)


# --- closed loop -------------------------------------------------------------------------


def test_closed_loop_recovers_base_parameters_and_predicts_torques(tmp_path, arm3, arm3_excitation):
    """Torques of a known perturbed model along the exciting trajectory plus noise: the weighted
    LS estimate is within 4 standard deviations of the true base parameters, the standard
    deviations are realistic (normalised errors have RMS ~ 1), and on a fresh trajectory the
    identified model's torques differ from the true noiseless ones by far less than the noise;
    the consistent model file reproduces them as well and loads back."""
    _, robot = arm3
    base, exc = arm3_excitation
    true = perturbed_robot(robot, 0.2, seed=11)
    sigma = np.array([1.0, 1.0, 0.5])
    meas = simulate_measurements(true, exc.trajectory, rate_hz=100.0, periods=2, tau_noise=sigma, seed=12)
    ident = identify(robot, base, Derivatives(time=meas.time, q=meas.q, qd=meas.qd, qdd=meas.qdd, tau=meas.tau))
    truth = base.base_values(standard_parameters(true))
    z = (ident.values - truth) / ident.std
    assert np.max(np.abs(z)) < 4.0, z
    assert 0.5 < np.sqrt(np.mean(z**2)) < 1.6
    assert np.allclose(ident.sigma, sigma, rtol=0.15)
    # fresh trajectory: random rest-to-rest Fourier series inside the limits
    fresh = optimise_excitation(robot, base, harmonics=4, period=6.0, n_samples=40, steps=0, seed=99).trajectory
    t = np.linspace(0, fresh.period, 400)
    q, qd, qdd, _ = (np.asarray(x) for x in fresh.sample(t))
    tau_true = _id_batch(true, q, qd, qdd)
    pred = ident.predict(np.asarray(stacked_regressor(robot, q, qd, qdd)))
    rms = np.sqrt(np.mean((pred - tau_true) ** 2, axis=0))
    assert np.all(rms < 0.3 * sigma), rms
    nominal_rms = np.sqrt(np.mean((_id_batch(robot, q, qd, qdd) - tau_true) ** 2, axis=0))
    assert np.all(rms < 0.5 * nominal_rms)  # closer to the truth than the nominal model
    # physically consistent model file that reproduces the base parameters
    cons = consistent_parameters(robot, base, ident.values, information=ident.information)
    assert cons.consistent and np.all(cons.min_eig > 0)
    ident_robot = robot_with_parameters(robot, cons.p)
    out = write_mjcf(ident_robot, str(tmp_path / "arm3_identified.xml"))
    chk = check_model_file(out, ident_robot, cons.p)
    assert chk["max_rel"] <= 1e-10 and chk["names_match"]
    rms_file = np.sqrt(np.mean((_id_batch(chk["robot"], q, qd, qdd) - tau_true) ** 2, axis=0))
    assert np.all(rms_file < 0.5 * sigma), (rms_file, cons.mode, cons.chi2)


def test_closed_loop_with_filtered_derivatives(arm3, arm3_excitation):
    """Same, but qd and qdd come from filtering noisy q (1 kHz... here 200 Hz, 1e-4 rad noise):
    torques on a fresh trajectory within the torque noise level."""
    _, robot = arm3
    base, exc = arm3_excitation
    true = perturbed_robot(robot, 0.2, seed=21)
    sigma = np.array([1.0, 1.0, 0.5])
    meas = simulate_measurements(true, exc.trajectory, rate_hz=200.0, periods=2, tau_noise=sigma, q_noise=1e-4, seed=22)
    data = filtered_derivatives(meas.time, meas.q, meas.tau, cutoff_hz=5.0)
    assert data.filtered and data.q.shape[0] < meas.q.shape[0]
    ident = identify(robot, base, data)
    fresh = optimise_excitation(robot, base, harmonics=4, period=6.0, n_samples=40, steps=0, seed=98).trajectory
    q, qd, qdd, _ = (np.asarray(x) for x in fresh.sample(np.linspace(0, fresh.period, 400)))
    tau_true = _id_batch(true, q, qd, qdd)
    pred = ident.predict(np.asarray(stacked_regressor(robot, q, qd, qdd)))
    rms = np.sqrt(np.mean((pred - tau_true) ** 2, axis=0))
    assert np.all(rms < sigma), rms


# --- data file and CLI -------------------------------------------------------------------


def test_cli_identify_end_to_end(tmp_path, arm3, capsys):
    """`jaxwaiter identify --simulate --no-derivatives` writes a csv of time, q_, tau_ (the
    feedforward.csv column names); `jaxwaiter identify` filters q for qd, qdd, identifies,
    writes the MJCF model and the JSON report; the model loads back with load_robot (same
    joints, EE body, limits), its standard parameters equal the consistent set and its torques
    on the data match the identified base model to within the torque noise."""
    path, robot = arm3
    data = str(tmp_path / "data.csv")
    argv = ["identify", data, "--robot", path, "--simulate", "--steps", "0", "--period", "8", "--rate", "200", "--no-derivatives"]
    assert main(argv) == 0
    head = _text(data).splitlines()[0].split(",")
    assert head == ["time"] + [f"q_{j}" for j in robot.joint_names] + [f"tau_{j}" for j in robot.joint_names]
    out = str(tmp_path / "model" / "arm3_id.xml")
    assert main(["identify", data, "--robot", path, "--out", out, "--cutoff", "5"]) == 0
    text = capsys.readouterr().out
    assert "base parameters of 39" in text and "wrote" in text
    rep = _json(tmp_path / "model" / "arm3_id.json")
    truth = _json(tmp_path / "data.truth.json")
    assert rep["derivatives"].startswith("filtered") and rep["base_names"] == truth["base_names"]
    loaded = jw.load_robot(out)
    assert loaded.joint_names == robot.joint_names and loaded.ee_link == "tool"
    assert rep["consistent"] and rep["reload"]["max_abs"] <= 1e-10
    noise = np.array(list(truth["tau_noise_sigma"].values()))
    assert np.all(np.array(list(rep["reload"]["rms_torque_difference"].values())) < noise)
    assert np.all(np.array(list(rep["reload"]["rms_residual_model_file"].values())) < 1.5 * noise)
    for k in ("qd_max", "qdd_max", "qddd_max", "tau_max", "q_min", "q_max"):
        assert np.allclose(getattr(loaded, k), getattr(robot, k)), k


def test_bad_input_names_field_value_and_what_is_valid(tmp_path, arm3, capsys):
    path, robot = arm3
    names = robot.joint_names
    t = np.arange(30) * 0.01
    z = np.zeros((30, 3))
    good = write_csv(str(tmp_path / "good.csv"), names, t, z, z, z, z)
    assert read_csv(good, names).qd.shape == (30, 3)
    # a missing torque column
    lines = _text(good).splitlines()
    head = lines[0].split(",")
    k = head.index("tau_joint_2")
    bad = tmp_path / "missing.csv"
    bad.write_text("\n".join(",".join(x for i, x in enumerate(ln.split(",")) if i != k) for ln in lines))
    with pytest.raises(DataError, match=r"columns of .* = 'tau_joint_2' is invalid: present: the file needs \['time', 'q_joint_1'"):
        read_csv(str(bad), names)
    # qd for some joints only
    k = head.index("qd_joint_3")
    bad.write_text("\n".join(",".join(x for i, x in enumerate(ln.split(",")) if i != k) for ln in lines))
    with pytest.raises(DataError, match=r"\['qd_joint_3'\] is invalid: present for every joint or none"):
        read_csv(str(bad), names)
    # a non-numeric value and a short row
    rows = [ln.split(",") for ln in lines]
    rows[5][1] = "abc"
    bad.write_text("\n".join(",".join(r) for r in rows))
    with pytest.raises(DataError, match=r"q_joint_1 in row 6 of .* = 'abc' is invalid: a number"):
        read_csv(str(bad), names)
    rows[5][1] = "0"
    rows[7] = rows[7][:-2]
    bad.write_text("\n".join(",".join(r) for r in rows))
    with pytest.raises(DataError, match=r"row 8 of .* = '11 fields' is invalid: 13 fields, one per header column"):
        read_csv(str(bad), names)
    # non-uniform time when filtering, cutoff above Nyquist
    with pytest.raises(JaxwaiterError, match=r"time = 'steps from .* is invalid: uniform sampling"):
        filtered_derivatives(np.r_[t[:-1], 0.5], z, z)
    with pytest.raises(JaxwaiterError, match=r"cutoff_hz = 80.0 is invalid: a frequency in \(0, 50\) Hz"):
        filtered_derivatives(t, z, z, cutoff_hz=80.0)
    # unknown robot through the CLI: exit 2, message names the value and the built-ins
    assert main(["identify", good, "--robot", "ur10", "--out", str(tmp_path / "x.xml")]) == 2
    err = capsys.readouterr().err
    assert "robot file = 'ur10' is invalid" in err and "rx160" in err
    with pytest.raises(ModelError):
        jw.load_robot("ur10")
    # the data file does not exist / has a wrong joint set
    assert main(["identify", str(tmp_path / "nope.csv"), "--robot", path, "--out", str(tmp_path / "x.xml")]) == 2
    assert "data file = " in capsys.readouterr().err
    other = write_csv(str(tmp_path / "two.csv"), ("a", "b"), t, z[:, :2], z[:, :2])
    assert main(["identify", other, "--robot", path, "--out", str(tmp_path / "x.xml")]) == 2
    assert "'q_joint_1'" in capsys.readouterr().err
    assert main(["identify", good, "--robot", path]) == 2
    assert "--out = None is invalid" in capsys.readouterr().err
    # too few samples for the base parameters
    base = base_from_regressor(stacked_regressor(robot, *random_states(robot, 40, 1)), parameter_names(robot))
    with pytest.raises(JaxwaiterError, match=r"samples = 2 is invalid"):
        identify(robot, base, Derivatives(time=t[:2], q=z[:2], qd=z[:2], qdd=z[:2], tau=z[:2]))
    # the Fourier trajectory's samples shapes
    tr = FourierTrajectory(a=np.zeros((3, 4)), b=np.zeros((3, 4)), q0=np.zeros(3), period=2.0)
    assert np.asarray(tr.sample(np.linspace(0, 2, 7))[0]).shape == (7, 3)
    assert max(limit_use(robot, tr, 20).values()) < 1.0
