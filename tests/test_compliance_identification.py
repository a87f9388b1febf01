"""Joint stiffness and damping from motor and link angles (``identification.compliance``): data
from C MuJoCo's flexible arm (the paper's six-joint RX160 stand-in with the cups rigidly on the
tray, ``verification.compliant``'s model), encoder noise added; the least-squares K, D against
the values MuJoCo simulated, the deflection predicted on a held-out motion, and bad input."""

import numpy as np
import pytest

from jaxwaiter.errors import ScenarioError
from jaxwaiter.identification import compliance as IC
from jaxwaiter.scenario.scenario import load_scenario

THETA_NOISE, Q_NOISE = 1e-6, 5e-6
"""[rad] encoder noise: motor side (through the gear), link side (about one arc second)."""


@pytest.fixture(scope="module")
def flex():
    """The scenario, a 6 s excitation at 1 kHz (fitted), a 3 s one (held out), and the estimate."""
    scen = load_scenario("paper_compliant")
    q0 = np.asarray(scen.q0)
    fit = IC.excitation(scen.robot, q_center=q0, period=6.0, harmonics=10, limit_fraction=0.8, seed=0)
    held = IC.excitation(scen.robot, q_center=q0, period=3.0, harmonics=6, limit_fraction=0.7, seed=5)
    rec = IC.simulate_flexible(scen, scen.compliance, fit, theta_noise=THETA_NOISE, q_noise=Q_NOISE, seed=3)
    rec_held = IC.simulate_flexible(scen, scen.compliance, held, theta_noise=THETA_NOISE, q_noise=Q_NOISE, seed=4)
    return scen, rec, rec_held, IC.identify_compliance(scen.robot, scen.cups, rec)


def test_stiffness_and_damping_recovered_from_mujoco_data(flex):
    """K within 5 % (measured: 2e-4), D within 20 % (measured: 4 %) of the simulated values, and
    each error within four of its own standard deviations (the uncertainty is honest). D is the
    weak one: its torque D delta' is a few percent of the spring's at the excitation's
    frequencies, so encoder noise on delta' limits it (measured std 3-6 %)."""
    scen, _, _, est = flex
    K, D = np.asarray(scen.compliance.stiffness), np.asarray(scen.compliance.damping)
    assert np.all(np.abs(est.stiffness / K - 1) < 0.05), est.stiffness / K - 1
    assert np.all(np.abs(est.damping / D - 1) < 0.20), est.damping / D - 1
    assert np.all(np.abs(est.stiffness - K) < 4 * est.stiffness_std), (est.stiffness - K) / est.stiffness_std
    assert np.all(np.abs(est.damping - D) < 4 * est.damping_std), (est.damping - D) / est.damping_std
    assert np.all(est.deflection_rms > 20 * Q_NOISE)  # the springs really deflect
    table = est.table(0.5)
    assert np.allclose(table["stiffness"], est.stiffness) and table["residual_acc_max"] == 0.5


def test_deflection_predicted_on_a_held_out_motion(flex):
    """The held-out motion's deflection simulated from its motor angles with the estimate stays
    within 5 % of the measured deflection's RMS per joint (measured 0.6-1.8 %); with K 10 % off
    it misses by more than that on every joint (measured 13-57 %)."""
    scen, _, rec_held, est = flex
    good = IC.validate_compliance(scen.robot, scen.cups, est, rec_held)
    assert np.all(good["relative_error"] < 0.05), good["relative_error"]
    off = IC.JointCompliance(stiffness=est.stiffness * 1.1, damping=est.damping, cutoff_hz=est.cutoff_hz)
    bad = IC.validate_compliance(scen.robot, scen.cups, off, rec_held)
    assert np.all(bad["relative_error"] > 0.05), bad["relative_error"]


@pytest.mark.parametrize("change, field", [
    (lambda r: IC.FlexRecording(time=r.time, theta=r.theta[:, :5], q=r.q), "recording.theta"),
    (lambda r: IC.FlexRecording(time=r.time[:50], theta=r.theta[:50], q=r.q[:50]), "recording.time"),
    (lambda r: IC.FlexRecording(time=r.time, theta=r.theta, q=np.where(np.arange(6) == 2, np.nan, r.q)), "recording.q[0, 2]"),
])
def test_bad_recording_names_the_field(flex, change, field):
    scen, rec, _, _ = flex
    with pytest.raises(ScenarioError) as e:
        IC.identify_compliance(scen.robot, scen.cups, change(rec))
    assert str(e.value).startswith(f"{field} = "), str(e.value)


def test_cutoff_above_nyquist_and_unreachable_excitation_name_the_field(flex):
    scen, rec, _, _ = flex
    with pytest.raises(ScenarioError, match=r"^cutoff_hz = 600\.0"):
        IC.identify_compliance(scen.robot, scen.cups, rec, cutoff_hz=600.0)
    with pytest.raises(ScenarioError, match=r"^limit_fraction = 0\.01 .*limit use at rest"):
        IC.excitation(scen.robot, q_center=np.asarray(scen.q0), limit_fraction=0.01)


def test_files_give_a_compliance_table_a_scenario_loads(flex, tmp_path):
    """``jaxwaiter identify --compliance``'s pipeline: recordings as CSV, the [compliance] table
    written, then read by the scenario parser with the estimate's numbers."""
    import tomllib

    from jaxwaiter.scenario.compliance import parse_compliance

    scen, rec, rec_held, est = flex
    names = scen.robot.joint_names
    IC.write_recording(str(tmp_path / "fit.csv"), names, rec)
    IC.write_recording(str(tmp_path / "held.csv"), names, rec_held)
    rep = IC.identify_compliance_file(str(tmp_path / "fit.csv"), scen, str(tmp_path / "c.toml"), validate=str(tmp_path / "held.csv"))
    with open(tmp_path / "c.toml", "rb") as f:
        comp = parse_compliance(tomllib.load(f)["compliance"], len(names))
    assert np.allclose(np.asarray(comp.stiffness), est.stiffness, rtol=1e-5)
    assert np.allclose(np.asarray(comp.damping), est.damping, rtol=1e-5)
    assert float(comp.residual_acc_max) == float(scen.compliance.residual_acc_max)
    assert max(rep["validation"]["deflection_relative_error"].values()) < 0.05
    (tmp_path / "bad.csv").write_text("time,q_joint_1\n0,1\n")
    with pytest.raises(ScenarioError, match=r"^columns of .*bad\.csv.*theta_joint_1"):
        IC.identify_compliance_file(str(tmp_path / "bad.csv"), scen, str(tmp_path / "d.toml"))
    assert not (tmp_path / "d.toml").exists()
