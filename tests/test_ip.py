"""The interior-point solver's building blocks: the structured node derivatives against plain
autodiff, and the interior start of a warm start."""

import jax
import jax.numpy as jnp
import numpy as np

import jaxwaiter as jw
from jaxwaiter.problem import node_constraints
from jaxwaiter.solver.kkt import constraints
from jaxwaiter.solver.init import initial_guess
from jaxwaiter.solver.types import Multipliers
from jaxwaiter.solver.kkt import kkt_residual
from jaxwaiter.solver.ip import _derivatives, interior_start, node_derivatives, stationarity
from jaxwaiter.solver.row_derivatives import value_jacobian_hessian


def test_structured_node_hessian_equals_plain_forward_over_reverse():
    """node_derivatives assumes the torques and cup wrenches are linear in qdd; a bug in that
    split (or a nonlinear qdd term) shows up against plain autodiff of node_constraints."""
    scen = jw.load_scenario("paper").replace(N=8)
    rng = np.random.default_rng(7)
    n = scen.robot.n_joints
    q = np.asarray(scen.q0) + rng.uniform(-0.5, 0.5, n)
    te = 1.3
    x = jnp.asarray(np.concatenate([q, te * rng.uniform(-1.5, 1.5, n), te**2 * rng.uniform(-8, 8, n), [te]]))
    m = node_constraints(scen, x).shape[0]
    z = jnp.asarray(rng.uniform(0.0, 2.0, m))
    c1, j1, h1 = jw.jit(lambda sc, xx, zz: node_derivatives(sc, xx, zz))(scen, x, z)
    c0, j0, h0 = jw.jit(lambda sc, xx, zz: value_jacobian_hessian(lambda y: node_constraints(sc, y), xx, zz, True))(scen, x, z)
    np.testing.assert_allclose(c1, c0, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(j1, j0, rtol=1e-9, atol=1e-9 * float(jnp.max(jnp.abs(j0))))
    np.testing.assert_allclose(h1, h0, rtol=1e-8, atol=1e-9 * float(jnp.max(jnp.abs(h0))))
    assert float(jnp.max(jnp.abs(h0[2 * n : 3 * n, 2 * n : 3 * n]))) > 1e-6  # the margins' curvature in qdd is there


def test_partial_newton_euler_curvature_selects_the_nodes_with_the_largest_duals():
    """``node_derivatives_batch`` with a fraction of the nodes: where only that many nodes carry
    torque / cup duals, the selection finds them and the Hessian is exact at every node; with
    duals everywhere, the chosen nodes are exact and the others lack exactly the Newton-Euler
    curvature (a wrong index, scatter or chain rule shows up against the exact per-node
    derivatives)."""
    from jaxwaiter.solver.ip import _node_first_order, node_derivatives_batch

    scen = jw.load_scenario("paper").replace(N=7)
    rng = np.random.default_rng(3)
    n = scen.robot.n_joints
    te = 1.1
    q = np.asarray(scen.q0)[None, :] + rng.uniform(-0.5, 0.5, (8, n))
    s = jnp.asarray(np.concatenate([q, te * rng.uniform(-1.5, 1.5, (8, n)), te**2 * rng.uniform(-8, 8, (8, n)), np.full((8, 1), te)], axis=1))
    m = node_constraints(scen, s[0]).shape[0]
    z = rng.uniform(0.1, 2.0, (8, m))
    exact = jw.jit(lambda sc, ss, zz: jax.vmap(lambda x, y: node_derivatives(sc, x, y))(ss, zz))
    part = jw.jit(lambda sc, ss, zz: node_derivatives_batch(sc, ss, zz, 0.5))  # 4 of 8 nodes
    keep = np.array([1, 2, 5, 6])
    z_few = z.copy()
    z_few[np.setdiff1d(np.arange(8), keep), 6 * n :] = 0.0  # no torque / cup duals elsewhere
    for a, b in zip(part(scen, s, jnp.asarray(z_few)), exact(scen, s, jnp.asarray(z_few))):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10 * float(jnp.max(jnp.abs(b))))
    z_all = z.copy()
    z_all[keep, 6 * n :] *= 10.0  # the largest duals at ``keep``
    _, _, h_p = part(scen, s, jnp.asarray(z_all))
    _, _, h_e = exact(scen, s, jnp.asarray(z_all))
    h_r = jax.vmap(lambda x, y: _node_first_order(scen, x, y)[2])(s, jnp.asarray(z_all))
    h_r = 0.5 * (h_r + jnp.swapaxes(h_r, 1, 2))
    rest = np.setdiff1d(np.arange(8), keep)
    scale = float(jnp.max(jnp.abs(h_e)))
    np.testing.assert_allclose(h_p[keep], h_e[keep], rtol=1e-10, atol=1e-10 * scale)
    np.testing.assert_allclose(h_p[rest], h_r[rest], rtol=1e-10, atol=1e-10 * scale)
    assert float(jnp.max(jnp.abs(h_e[rest] - h_r[rest]))) > 1e-6 * scale  # the dropped curvature is not zero


def test_hessian_nodes_outside_zero_one_is_refused_naming_the_field():
    import pytest

    for bad in (0.0, -0.5, 1.5):
        with pytest.raises(ValueError, match=r"hessian_nodes = .* is invalid.*\(0, 1\]"):
            jw.SolverOptions().with_ip(hessian_nodes=bad)
    assert jw.SolverOptions().with_ip(hessian_nodes=1.0).ip.hessian_nodes == 1.0


def test_interior_start_moves_a_boundary_point_inside_by_slowing_it_down():
    scen = jw.load_scenario("paper").replace(N=8)
    g = initial_guess(scen)
    n = scen.robot.n_joints
    # speed the guess up until some constraint is violated, as an optimum sits on its boundary
    from jaxwaiter.solver.integrator import rollout
    from jaxwaiter.problem import start_state

    fast = rollout(start_state(scen), g.s[0, 3 * n] * 0.6, g.v, scen.N)
    c = constraints(scen, fast, g.v)
    assert max(float(jnp.max(c.node)), float(jnp.max(c.interval))) > 0.0
    s, v = jw.jit(interior_start)(scen, fast, g.v)
    c = constraints(scen, s, v)
    assert float(jnp.max(c.node)) < 0.0 and float(jnp.max(c.interval)) < 0.0
    assert g.s[0, 3 * n] * 0.6 < float(s[0, 3 * n]) <= g.s[0, 3 * n] * 1.2
    np.testing.assert_array_equal(v, g.v)


def test_adjoint_stationarity_equals_autodiff_through_the_rollout():
    """The interior point's stationarity (per-stage gradients + adjoint of the roll-out) is the
    quantity kkt.kkt_residual gets by reverse mode through the whole Lagrangian."""
    scen = jw.load_scenario("paper").replace(N=8)
    g = initial_guess(scen)
    rng = np.random.default_rng(11)
    c = constraints(scen, g.s, g.v)
    lam = Multipliers(jnp.asarray(rng.uniform(0, 1, c.node.shape)), jnp.asarray(rng.uniform(0, 1, c.interval.shape)),
                      jnp.asarray(rng.normal(size=c.terminal.shape)))

    def both(sc, s, v, lam):
        d = _derivatives(sc, s, v, lam.node, lam.interval, True)
        return stationarity(sc, s, d, lam.node, lam.interval, lam.terminal), kkt_residual(sc, s, v, lam)[0]

    mine, ref = jw.jit(both)(scen, g.s, g.v, lam)
    assert float(ref) > 1e-3
    np.testing.assert_allclose(float(mine), float(ref), rtol=1e-10)


def test_interval_derivatives_in_te_and_v_equal_plain_autodiff_over_the_whole_interval():
    """The interval rows and the smoothing term are differentiated in (t_e, v) only and scattered
    into [ns + n]; a row that also depended on q, qd or qdd would show up here."""
    from jaxwaiter.problem import interval_constraints, smoothing_residual

    scen = jw.load_scenario("paper").replace(N=8)
    g = initial_guess(scen)
    rng = np.random.default_rng(5)
    c = constraints(scen, g.s, g.v)
    z_int = jnp.asarray(rng.uniform(0, 1, c.interval.shape))
    s = g.s.at[:, :-1].add(jnp.asarray(rng.normal(scale=0.1, size=g.s[:, :-1].shape)))
    v = g.v * jnp.asarray(rng.uniform(0.5, 1.5, g.v.shape))
    ns = s.shape[1]

    def plain(sc, xu, z):
        rows = lambda y: interval_constraints(sc, y[:ns], y[ns:])  # noqa: E731
        obj = lambda y: jnp.sum(smoothing_residual(sc, y[:ns], y[ns:]) ** 2)  # noqa: E731
        c_, j_, h_ = value_jacobian_hessian(rows, xu, z, True)
        return c_, j_, h_ + jax.hessian(obj)(xu), jax.grad(obj)(xu)

    d = jw.jit(lambda sc, s_, v_, z: _derivatives(sc, s_, v_, jnp.zeros((s_.shape[0], c.node.shape[1])), z, True))(scen, s, v, z_int)
    ref = jw.jit(lambda sc, xu, z: jax.vmap(lambda a, b: plain(sc, a, b))(xu, z))(scen, jnp.concatenate([s[:-1], v], axis=1), z_int)
    for mine, want in zip((d.c_int, d.j_int, d.h_int, d.g_obj_int), ref):
        assert float(jnp.max(jnp.abs(want))) > 0.0
        np.testing.assert_allclose(mine, want, rtol=1e-12, atol=1e-14 * float(jnp.max(jnp.abs(want))))
