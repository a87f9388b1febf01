"""Cup contact wrenches against closed forms, and the four conditions' gradients."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxwaiter as jw
from jaxwaiter.dynamics.contact import margins_at

G = 9.81
GANTRY = """<robot name="gantry">
  <link name="base"/>
  <link name="cx"><inertial><mass value="5"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="cy"><inertial><mass value="4"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="cz"><inertial><mass value="3"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="spin"><inertial><mass value="2"/><inertia ixx="0.05" iyy="0.05" izz="0.05" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="plate"/>
  <joint name="x" type="prismatic"><parent link="base"/><child link="cx"/><axis xyz="1 0 0"/><limit lower="-2" upper="2" effort="1000" velocity="3"/></joint>
  <joint name="y" type="prismatic"><parent link="cx"/><child link="cy"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1000" velocity="3"/></joint>
  <joint name="z" type="prismatic"><parent link="cy"/><child link="cz"/><origin xyz="0 0 1"/><axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="1000" velocity="3"/></joint>
  <joint name="theta" type="revolute"><parent link="cz"/><child link="spin"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="100" velocity="3"/></joint>
  <joint name="plate_fixed" type="fixed"><parent link="spin"/><child link="plate"/><origin xyz="0 0 0.05"/></joint>
</robot>
"""


@pytest.fixture(scope="module")
def gantry(tmp_path_factory):
    path = tmp_path_factory.mktemp("gantry") / "gantry.urdf"
    path.write_text(GANTRY)
    return jw.load_robot(str(path), ee_link="plate")


def _cup(position=(0.0, 0.0), mass=0.3, r0=0.03, mu0=0.6, height=0.1):
    return jw.stack_cups([jw.make_cup(list(position), mass, r0, mu0, height=height)])


def test_cup_at_rest_on_level_tray(gantry):
    cups = _cup()
    z = jnp.zeros(4)
    w = np.asarray(jw.contact_wrenches_tray(gantry, cups, z, z, z))[0]
    np.testing.assert_allclose(w, [0, 0, 0.3 * G, 0, 0, 0], atol=1e-12)
    m = margins_at(gantry, cups, z, z, z)
    np.testing.assert_allclose([m.lift[0], m.slip[0], m.tip[0], m.twist[0]], [-1.0, -0.6, -1.0, -0.4], atol=1e-5)


def test_paper_start_is_level_so_cups_feel_only_gravity():
    scen = jw.load_scenario("paper")
    z = jnp.zeros(6)
    w = np.asarray(jw.contact_wrenches_tray(scen.robot, scen.cups, scen.q0, z, z))
    m = np.asarray(scen.cups.mass)
    np.testing.assert_allclose(w[:, 2], m * G, rtol=1e-12)
    np.testing.assert_allclose(w[:, [0, 1, 3, 4, 5]], 0.0, atol=1e-12)


@pytest.mark.parametrize("theta", [0.0, 0.7, -2.1])
def test_linear_acceleration_gives_f_equals_m_a_and_tipping_moment(gantry, theta):
    mass, height = 0.3, 0.1
    cups = _cup(position=(0.04, -0.02), mass=mass, height=height)
    a = np.array([2.5, -1.2, 0.8])
    q = jnp.asarray([0.3, -0.2, 0.1, theta])
    qd = jnp.asarray([0.5, 0.4, -0.3, 0.0])  # pure translation: velocity plays no role
    qdd = jnp.asarray([*a, 0.0])
    w = np.asarray(jw.contact_wrenches_tray(gantry, cups, q, qd, qdd))[0]
    rz = np.array([[np.cos(theta), -np.sin(theta), 0], [np.sin(theta), np.cos(theta), 0], [0, 0, 1]])
    f_world = mass * (a + np.array([0, 0, G]))
    np.testing.assert_allclose(w[:3], rz.T @ f_world, atol=1e-12)
    h_c = height / 2
    m_world = np.cross([0, 0, h_c], f_world)
    np.testing.assert_allclose(w[3:], rz.T @ m_world, atol=1e-12)
    # tipping moment magnitude m |a_t| h_c, no twist
    np.testing.assert_allclose(np.hypot(w[3], w[4]), mass * np.hypot(a[0], a[1]) * h_c, rtol=1e-12)
    assert abs(w[5]) < 1e-14


def test_rotation_about_vertical_axis_centripetal_and_tangential(gantry):
    mass, R, height = 0.25, 0.35, 0.08
    cups = _cup(position=(R, 0.0), mass=mass, height=height, r0=0.03)
    omega, alpha, theta = 1.7, 3.0, 0.4
    q = jnp.asarray([0.0, 0.0, 0.0, theta])
    w = np.asarray(jw.contact_wrenches_tray(gantry, cups, q, jnp.asarray([0, 0, 0, omega]), jnp.zeros(4)))[0]
    # tray frame: the cup sits on the tray x axis, the axis of rotation through the origin
    np.testing.assert_allclose(w[:3], [-mass * omega**2 * R, 0.0, mass * G], atol=1e-12)
    np.testing.assert_allclose(np.hypot(w[0], w[1]), mass * omega**2 * R, rtol=1e-12)
    np.testing.assert_allclose(w[5], 0.0, atol=1e-14)
    # angular acceleration: tangential m alpha R and twisting moment I_zz alpha
    w2 = np.asarray(jw.contact_wrenches_tray(gantry, cups, q, jnp.zeros(4), jnp.asarray([0, 0, 0, alpha])))[0]
    izz = mass * 0.03**2 / 2
    np.testing.assert_allclose(w2[:3], [0.0, mass * alpha * R, mass * G], atol=1e-12)
    np.testing.assert_allclose(w2[5], izz * alpha, rtol=1e-12)


def test_margin_gradients_match_central_differences():
    scen = jw.load_scenario("paper")
    rng = np.random.default_rng(21)
    q = np.asarray(scen.q0) + rng.uniform(-0.3, 0.3, 6)
    qd, qdd = rng.uniform(-1.5, 1.5, 6), rng.uniform(-4, 4, 6)
    x0 = np.concatenate([q, qd, qdd])

    def margins(x):
        m = margins_at(scen.robot, scen.cups, x[:6], x[6:12], x[12:])
        return jnp.concatenate([m.lift, m.slip, m.tip, m.twist])

    jac = np.asarray(jax.jacfwd(margins)(jnp.asarray(x0)))
    h = 1e-6
    fd = np.stack(
        [(np.asarray(margins(jnp.asarray(x0 + h * e))) - np.asarray(margins(jnp.asarray(x0 - h * e)))) / (2 * h) for e in np.eye(18)],
        axis=1,
    )
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-7)


def test_gradient_defined_where_tangential_force_is_zero(gantry):
    cups = _cup()
    z = jnp.zeros(4)

    def slip(qdd):
        return margins_at(gantry, cups, z, z, qdd).slip[0] + margins_at(gantry, cups, z, z, qdd).twist[0]

    g = np.asarray(jax.grad(slip)(z))
    assert np.all(np.isfinite(g))
    # by symmetry the derivative of |f_t| at f_t = 0 is zero; only f_z's dependence on a_z remains
    np.testing.assert_allclose(g[:2], 0.0, atol=1e-12)
    assert g[2] < 0  # accelerating up presses the cup on: the margins improve


@pytest.mark.parametrize("coupling", [0.0, 0.5, 1.0])
def test_coupled_slip_condition_in_a_closed_form_spin(gantry, coupling):
    """A cup off the axis of an accelerating spin: f_t = m alpha R, M_z = I_zz alpha; the slip
    margin with coupling c is (m alpha R + c I_zz alpha / ((2/3) r0) - mu0 m g) / (m g), and the
    twist margin does not depend on c."""
    from jaxwaiter.dynamics.contact import contact_margins

    mass, R, r0, mu0, alpha = 0.25, 0.2, 0.03, 0.6, 4.0
    cups = _cup(position=(R, 0.0), mass=mass, r0=r0, mu0=mu0)
    qdd = jnp.asarray([0.0, 0.0, 0.0, alpha])
    w = jw.contact_wrenches_tray(gantry, cups, jnp.zeros(4), jnp.zeros(4), qdd)
    m = contact_margins(w, cups, slip_twist_coupling=coupling)
    izz = mass * r0**2 / 2
    expect = (mass * alpha * R + coupling * izz * alpha / (2 / 3 * r0) - mu0 * mass * G) / (mass * G)
    np.testing.assert_allclose(m.slip[0], expect, atol=1e-5)
    np.testing.assert_allclose(m.twist[0], contact_margins(w, cups).twist[0], atol=1e-15)
    # the two smooth rows the optimiser uses: this spin twists counter-clockwise (M_z > 0), so
    # the first row's friction budget is the coupled condition's and the second has the twist
    # term reversed; each row is (|f_t|^2 - budget^2) / (2 mu0 (m g)^2)
    f_t, turn = mass * alpha * R, coupling * izz * alpha / (2 / 3 * r0)
    budgets = np.array([mu0 * mass * G - turn, mu0 * mass * G + turn])
    rows = (f_t**2 - budgets**2) / (2 * mu0 * (mass * G) ** 2)
    np.testing.assert_allclose(m.slip_sides[0], rows, rtol=1e-6, atol=1e-9)
    assert np.sign(m.slip_sides[0, 0]) == np.sign(expect)  # the first row holds where the condition does
    spun_back = contact_margins(w * jnp.asarray([[1.0, 1.0, 1.0, 1.0, 1.0, -1.0]]), cups, slip_twist_coupling=coupling)
    np.testing.assert_allclose(spun_back.slip_sides[0], rows[::-1], rtol=1e-6, atol=1e-9)


def test_optimiser_rows_are_smooth_at_rest_and_agree_with_the_margins():
    """The optimiser's slip and tip rows have no kink where a cup rests on a level tray (no
    tangential force, no tipping moment): a one-sided difference quotient there matches the
    derivative (the norms' margins differ from theirs by the norm's slope, 1); at random wrenches
    each row has the sign of its condition's exact margin, and near the limit (f_z = m g) the same
    value to first order."""
    from jaxwaiter.dynamics.contact import contact_margins

    mass, r0, mu0 = 0.3, 0.04, 0.05
    cups = _cup(position=(0.0, 0.0), mass=mass, r0=r0, mu0=mu0)
    fs, ms = mass * G, mass * G * r0
    rest = jnp.asarray([[0.0, 0.0, fs, 0.0, 0.0, 0.0]])

    def rows(t, axis):
        m = contact_margins(rest.at[0, axis].add(t), cups)
        return jnp.concatenate([m.slip_sides[0], m.tip_smooth, m.slip, m.tip])

    for axis, scale, kinked in ((0, fs, 3), (3, ms, 4)):  # a tangential force (slip), a tipping moment (tip)
        h = 1e-4 * scale
        slope = jax.jvp(lambda t: rows(t, axis), (0.0,), (1.0,))[1]
        quotient = (rows(h, axis) - rows(0.0, axis)) / h
        np.testing.assert_allclose(quotient[:3], slope[:3], atol=0.01 / scale)  # the optimiser's rows
        assert abs(float(quotient[kinked] - slope[kinked])) > 0.5 / scale  # the norm's kink: slope 1 / scale
    w = jax.random.uniform(jax.random.PRNGKey(3), (400, 6), minval=-1.0, maxval=1.0) * jnp.asarray([[0.1, 0.1, 1.0, 0.05 * r0, 0.05 * r0, 0.05 * r0]]) * fs
    w = w.at[:, 2].add(fs)
    m = jax.vmap(lambda x: contact_margins(x[None], cups, eps=0.0))(w)
    held = np.asarray(m.twist[:, 0]) <= 0.0  # the slip rows' equivalence assumes the twist condition
    assert 50 < held.sum() < 400
    slip_rows = np.max(np.asarray(m.slip_sides[:, 0]), axis=-1)
    np.testing.assert_array_equal(np.sign(slip_rows[held]), np.sign(np.asarray(m.slip[held, 0])))
    np.testing.assert_array_equal(np.sign(np.asarray(m.tip_smooth[:, 0])), np.sign(np.asarray(m.tip[:, 0])))
    near = jnp.asarray([[mu0 * fs * (1 + 1e-4), 0.0, fs, 0.0, 0.0, 0.0]])
    mn = contact_margins(near, cups, eps=0.0)
    np.testing.assert_allclose(mn.slip_sides[0], [mn.slip[0], mn.slip[0]], rtol=1e-3)
    mt = contact_margins(jnp.asarray([[0.0, 0.0, fs, ms * (1 + 1e-4), 0.0, 0.0]]), cups, eps=0.0)
    np.testing.assert_allclose(mt.tip_smooth, mt.tip, rtol=1e-3)


def test_contact_model_is_named_in_the_scenario_and_coupled_by_default():
    """[ocp] contact_model picks the coupling: "coupled" (the default) c = 1, "paper" c = 0; an
    unknown name, or the old numeric key, is an error that names the field and what is valid."""
    import os
    import tomllib

    from jaxwaiter.scenario.scenario import builtin_scenario_path, scenario_from_dict

    path = builtin_scenario_path("paper")
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    data.setdefault("ocp", {}).pop("contact_model", None)
    default = scenario_from_dict(data, base_dir=os.path.dirname(path))
    assert default.contact_model == "coupled" and float(default.slip_twist_coupling) == 1.0
    for name, c in (("coupled", 1.0), ("paper", 0.0)):
        data["ocp"]["contact_model"] = name
        scen = scenario_from_dict(data, base_dir=os.path.dirname(path))
        assert scen.contact_model == name and float(scen.slip_twist_coupling) == c
    data["ocp"]["contact_model"] = "coulomb"
    with pytest.raises(ValueError, match=r"ocp.contact_model = 'coulomb' is invalid: one of \['coupled', 'paper'\]"):
        scenario_from_dict(data, base_dir=os.path.dirname(path))
    del data["ocp"]["contact_model"]
    data["ocp"]["slip_twist_coupling"] = 1.0
    with pytest.raises(ValueError, match="ocp.slip_twist_coupling.*ocp.contact_model"):
        scenario_from_dict(data, base_dir=os.path.dirname(path))


def test_required_friction_is_where_the_margins_change_sign(gantry):
    """The smallest mu at which a cup holds (``required_friction``) against the margins: with mu0
    a hair above it the slip and twist margins hold, a hair below one of them fails, for both
    contact models; a lifting cup needs infinite friction."""
    from jaxwaiter._pytree import replace
    from jaxwaiter.dynamics.contact import contact_margins, required_friction

    cups = _cup(position=(0.2, 0.0), mass=0.25, r0=0.03, mu0=0.6)
    w = jw.contact_wrenches_tray(gantry, cups, jnp.zeros(4), jnp.zeros(4), jnp.asarray([1.5, -0.8, 0.0, 6.0]))
    for c in (0.0, 1.0):
        mu = required_friction(w, cups, c)
        # by hand: (|f_t| + c |M_z| / ((2/3) r0)) / f_z, or twisting alone, whichever needs more
        f_t, f_z, m_z = float(jnp.linalg.norm(w[0, :2])), float(w[0, 2]), float(abs(w[0, 5]))
        np.testing.assert_allclose(mu[0], max(f_t + c * m_z / (2 / 3 * 0.03), m_z / (2 / 3 * 0.03)) / f_z, rtol=1e-12)
        for f, holds in ((1 + 1e-4, True), (1 - 1e-4, False)):
            m = contact_margins(w, replace(cups, mu0=mu * f), eps=0.0, slip_twist_coupling=c)
            assert bool(m.slip[0] <= 0 and m.twist[0] <= 0) == holds, (c, f, m)
    lifted = w.at[0, 2].set(-1.0)
    assert np.isinf(np.asarray(required_friction(lifted, cups))[0])
