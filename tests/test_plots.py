"""The figures draw every limit as a labelled line at its value, legends outside the data,
axes labelled with quantity and unit. A synthetic solution (tests/synthetic.py): the figures
read only arrays, so no solver is compiled."""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from synthetic import synthetic_solution

from jaxwaiter._pytree import replace
from jaxwaiter.dynamics.contact import contact_margins
from jaxwaiter.plots import figures, paper_figures
from jaxwaiter.scenario.scenario import load_scenario


@pytest.fixture(scope="module")
def case():
    scen = replace(load_scenario("paper"), N=20)
    return scen, synthetic_solution(scen, t_e=1.5, N=20)


@pytest.fixture(scope="module")
def figs(case):
    import matplotlib.pyplot as plt

    out = figures(*case)
    yield out
    for f in out.values():
        plt.close(f)


def _line(fig, gid):
    found = [ln for ax in fig.axes for ln in ax.get_lines() if ln.get_gid() == gid]
    assert len(found) == 1, f"expected one line with gid {gid!r}, found {len(found)}"
    return found[0]


@pytest.mark.parametrize("name, symbol", [("fig3b_accelerations.png", "qdd_max"), ("fig4_jerk.png", "qddd_max"), ("fig5_torques.png", "tau_max")])
def test_per_joint_limit_lines_at_the_limits(case, figs, name, symbol):
    scen, _ = case
    lim = scen.robot.limits()[symbol]
    for j, nm in enumerate(scen.robot.joint_names):
        for sign in ("+", "-"):
            ln = _line(figs[name], f"{symbol}:{sign}:{nm}")
            np.testing.assert_allclose(ln.get_ydata(), [float(f"{sign}1") * lim[j]] * 2, rtol=0, atol=0)
            assert ln.get_label() == f"{sign}{symbol}"


def test_joint_panels_plot_the_solution(case, figs):
    scen, sol = case
    for name, values in (("fig3b_accelerations.png", sol.qdd), ("fig5_torques.png", sol.tau)):
        axes = [a for a in figs[name].axes if a.get_visible()]
        assert len(axes) == scen.robot.n_joints
        for j, ax in enumerate(axes):
            data = [ln for ln in ax.get_lines() if ln.get_gid() is None]
            np.testing.assert_allclose(data[0].get_ydata(), np.asarray(values)[:, j])


def test_speed_panel_normalised_with_labelled_unit_lines(case, figs):
    scen, sol = case
    fig = figs["fig3_joints.png"]
    for sign in ("+", "-"):
        ln = _line(fig, f"qd_max:{sign}")
        np.testing.assert_array_equal(ln.get_ydata(), [float(f"{sign}1")] * 2)
        assert "qd_max" in ln.get_label()
    speeds = fig.axes[1].get_lines()[0].get_ydata()
    np.testing.assert_allclose(speeds, np.asarray(sol.qd)[:, 0] / float(scen.robot.qd_max[0]))


def _independent_contact_terms(scen, sol):
    """|f_t| + c |M_z| / ((2/3) r0), |M_t| and |M_z| from jaxwaiter's contact margins (each
    margin is (quantity - limit) / scale, with a 1e-6 smoothing)."""
    w = jnp.asarray(sol.wrench)
    cups = scen.cups
    m = jax.vmap(lambda wt: contact_margins(wt, cups, slip_twist_coupling=scen.slip_twist_coupling))(w)
    fs = np.asarray(cups.mass) * 9.81
    f_z = np.asarray(w[..., 2])
    mu, r0 = np.asarray(cups.mu0), np.asarray(cups.footprint_radius)
    slip = np.asarray(m.slip) * fs + mu * f_z
    tip = np.asarray(m.tip) * fs * r0 + r0 * f_z
    twist = np.asarray(m.twist) * fs * r0 + (2 / 3) * mu * r0 * f_z
    return slip, tip, twist, f_z


@pytest.mark.parametrize("coupling", [0.0, 1.0])
def test_contact_limits_and_the_coupled_slip_quantity(case, coupling):
    import matplotlib.pyplot as plt

    scen, sol = case
    scen = replace(scen, slip_twist_coupling=jnp.asarray(coupling))
    out = figures(scen, sol)
    try:
        slip, tip, twist, f_z = _independent_contact_terms(scen, sol)
        mu, r0 = np.asarray(scen.cups.mu0), np.asarray(scen.cups.footprint_radius)
        f6, f7 = out["fig6_forces.png"], out["fig7_tip_twist.png"]
        tol = 1e-4  # the margins' smoothing, relative to m g
        for i, cn in enumerate(scen.cup_names):
            np.testing.assert_allclose(_line(f6, f"mu0 f_z:{cn}").get_ydata(), mu[i] * f_z[:, i], rtol=1e-12)
            np.testing.assert_allclose(_line(f7, f"r0 f_z:{cn}").get_ydata(), r0[i] * f_z[:, i], rtol=1e-12)
            np.testing.assert_allclose(_line(f7, f"(2/3) mu0 r0 f_z:{cn}").get_ydata(), 2 / 3 * mu[i] * r0[i] * f_z[:, i], rtol=1e-12)
            data = [ln for ln in f6.axes[0].get_lines() if ln.get_gid() is None]
            np.testing.assert_allclose(data[i].get_ydata(), slip[:, i], atol=tol)
            assert ("|M_z|" in data[i].get_label()) == (coupling > 0)
            tips = [ln for ln in f7.axes[0].get_lines() if ln.get_gid() is None]
            twists = [ln for ln in f7.axes[1].get_lines() if ln.get_gid() is None]
            np.testing.assert_allclose(tips[i].get_ydata(), tip[:, i], atol=tol * r0[i])
            np.testing.assert_allclose(twists[i].get_ydata(), twist[:, i], atol=tol * r0[i])
        np.testing.assert_array_equal(_line(f6, "f_z >= 0").get_ydata(), [0.0, 0.0])
        if coupling:
            assert "Coupled" in f6.axes[0].get_title()
    finally:
        for f in out.values():
            plt.close(f)


def test_legends_outside_the_axes_and_axes_labelled_with_units(figs):
    for name, fig in figs.items():
        fig.canvas.draw()
        r = fig.canvas.get_renderer()
        axes = [a for a in fig.axes if a.get_visible()]
        legends = [a.get_legend() for a in axes if a.get_legend() is not None] + list(fig.legends)
        assert legends, name
        for leg in legends:
            lb = leg.get_window_extent(r)
            for a in axes:
                ab = a.get_window_extent(r)
                overlap_w = min(lb.x1, ab.x1) - max(lb.x0, ab.x0)
                overlap_h = min(lb.y1, ab.y1) - max(lb.y0, ab.y0)
                assert overlap_w <= 0 or overlap_h <= 0, f"{name}: legend overlaps axes {a.get_title()!r}"
        for a in axes:
            ylabel = a.get_ylabel() or (fig.get_supylabel() if hasattr(fig, "get_supylabel") else fig._supylabel.get_text())
            assert "(" in ylabel and ylabel.endswith(")"), f"{name}: y label {ylabel!r} has no unit"
        assert any(a.get_xlabel() == "time t (s)" for a in axes), name


def test_paper_figures_writes_the_pngs(case, tmp_path):
    paths = paper_figures(*case, str(tmp_path))
    names = [os.path.basename(p) for p in paths]
    assert names == ["fig3_joints.png", "fig3b_accelerations.png", "fig4_jerk.png", "fig5_torques.png", "fig6_forces.png", "fig7_tip_twist.png"]
    from PIL import Image

    for p in paths:
        with Image.open(p) as im:
            assert np.asarray(im.convert("L")).std() > 10, p
