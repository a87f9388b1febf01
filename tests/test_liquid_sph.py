"""Validation of the SPH code (jaxwaiter.liquid.sph) against closed-form and published results.

Small sizes, CPU. The SPH runs in float32 (see the module doc); tolerances are stated per test.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxwaiter.liquid import geometry, motion, neighbors, sph, validation
from jaxwaiter.liquid.slosh_model import cylinder_frequency


def test_neighbor_list_matches_brute_force():
    rng = np.random.default_rng(0)
    for d in (2, 3):
        x = rng.uniform(0.0, 0.05, (300, d)).astype(np.float32)
        x[:5] += 0.2  # outside the box: clipped into edge cells, distances stay exact
        active = rng.uniform(size=300) > 0.1
        radius = 0.008
        grid = neighbors.make_grid([0.0] * d, [0.05] * d, radius, max_per_cell=64, max_neighbors=64)
        nl = neighbors.neighbor_list(grid, jnp.asarray(x), jnp.asarray(active), radius)
        assert not bool(nl.overflow)
        dist = np.linalg.norm(x[:, None] - x[None], axis=-1)
        want = (dist < radius) & active[:, None] & active[None, :] & ~np.eye(300, dtype=bool)
        idx = np.asarray(nl.index)
        got = np.zeros_like(want)
        for i in range(300):
            j = idx[i][idx[i] < 300]
            got[i, j] = True
        np.testing.assert_array_equal(got, want)
    # overflow is reported, not silent
    small = neighbors.make_grid([0.0] * 3, [0.05] * 3, radius, max_per_cell=2, max_neighbors=2)
    assert bool(neighbors.neighbor_list(small, jnp.asarray(x), jnp.asarray(active), radius).overflow)


def test_sph_lists_match_brute_force():
    """The SPH's two lists: each fluid slot's neighbours among all particles (itself and
    spilled particles excluded) and each wall particle's fluid neighbours, within 2h + skin."""
    dx = 0.004
    par = sph.SPHParams(dx=dx)
    cup = geometry.ConicalCup(0.01, 0.012, 0.02)
    parts = geometry.cup_particles(cup, 0.012, dx)
    r = cup.r_top + 4 * dx
    sy = sph.make_system(parts, par, lower=(-r, -r, -4 * dx), upper=(r, r, 0.03), cup=cup)
    rng = np.random.default_rng(1)
    nf = sy.n_fluid
    x = np.asarray(sy.x0).copy()
    x[:nf] += rng.uniform(-0.3 * dx, 0.3 * dx, (nf, 3))
    active = np.ones(len(x), bool)
    active[rng.choice(nf, 10, replace=False)] = False
    lists = sph.build_lists(par, sy, jnp.asarray(x, jnp.float32), jnp.asarray(active))
    assert not bool(lists.overflow)
    radius = 2.0 * float(par.h) * (1.0 + par.skin)
    dist = np.linalg.norm(x[:nf, None] - x[None], axis=-1)
    want = (dist < radius) & active[None, :] & active[:nf, None]
    want[np.arange(nf), np.arange(nf)] = False
    got = np.zeros_like(want)
    for i, row in enumerate(np.asarray(lists.fluid)):
        got[i, row[row < len(x)]] = True
    np.testing.assert_array_equal(got, want)
    dist_w = np.linalg.norm(x[nf:, None] - x[None, :nf], axis=-1)
    want_w = (dist_w < radius) & active[None, :nf]
    got_w = np.zeros_like(want_w)
    for k, row in enumerate(np.asarray(lists.wall)):
        got_w[k, row[row < nf]] = True
    np.testing.assert_array_equal(got_w, want_w)


def test_hydrostatic_pressure_still_column_2d():
    """Still 2-D column, H = 0.1 m, dx = H / 20, 0.3 s: p = rho g (H - y) within 5 % of rho g H
    (mean abs error below the top two layers), slope within 5 % of rho g, fluid at rest."""
    H = 0.1
    y, p, res = validation.hydrostatic_column_2d(height=H, dx=0.005, t_end=0.3)
    assert not bool(jnp.any(res.records.overflow)) and bool(res.skin_ok)
    sel = y < H - 0.01
    p_ref = 1000.0 * 9.81 * (H - y[sel])
    err = np.mean(np.abs(p[sel] - p_ref)) / (1000.0 * 9.81 * H)
    slope = np.polyfit(p_ref, p[sel], 1)[0]
    assert err < 0.05, err
    assert abs(slope - 1.0) < 0.05, slope
    assert float(res.records.v_max[-1]) < 0.05 * math.sqrt(9.81 * H)


def test_dam_break_front_martin_moyce():
    """2-D dam break a x 2a, a = 0.05 m, dx = a / 10: front Z(T) within 10 % of Martin & Moyce
    (1952, n^2 = 2) at T = 1.2, 2.0, 2.5 (coarse resolution; SPH runs slightly ahead early)."""
    tt, z, res = validation.dam_break_2d(a=0.05, n=10, t_star_end=2.6)
    assert not bool(jnp.any(res.records.overflow)) and bool(res.skin_ok)
    ref = validation.MARTIN_MOYCE_N2_2[1:4]
    z_sph = np.interp(ref[:, 0], tt, z)
    rel = np.abs(z_sph - ref[:, 1]) / ref[:, 1]
    assert np.all(rel < 0.10), (z_sph, ref[:, 1])
    # and the front moves: a broken dam must not stand still
    assert z_sph[-1] > 2.5


def test_first_sloshing_frequency_cylinder_3d():
    """3-D upright cylinder R = 0.02 m filled to h = 0.02 m, dx = R / 5: first mode within 5 %
    of linear theory omega^2 = (g xi / R) tanh(xi h / R), xi = 1.8412 (4.66 Hz)."""
    R = h = 0.02
    cup = geometry.ConicalCup(R, R, 0.045)
    f, _, _, res = validation.sloshing_frequency(cup, h, R / 5, t_end=0.33)
    assert not bool(jnp.any(res.records.overflow))
    f_th = float(cylinder_frequency(R, h)) / (2 * math.pi)
    assert abs(f - f_th) / f_th < 0.05, (f, f_th)


def test_spill_detection_and_ballistic_landing():
    """A small cup under a strong lateral acceleration spills: spilled particles leave the
    simulation with a spill time, and their landing points follow the ballistic formula."""
    cup = geometry.ConicalCup(0.01, 0.012, 0.02)
    dx = 0.0025
    parts = geometry.cup_particles(cup, 0.016, dx)
    par = sph.SPHParams(dx=dx, c0=6.0, alpha=0.1)
    r = cup.r_top + 4 * dx
    sy = sph.make_system(parts, par, lower=(-r, -r, -4 * dx), upper=(r, r, 0.03), cup=cup, fill_height=0.016)
    mo = motion.at_rest(3, acc=[12.0, 0.0, 0.0])
    mo = motion.ContainerMotion(mo.dt, mo.rot, mo.pos.at[:, 2].set(1.0), mo.vel.at[:, 0].set(0.5), mo.acc,
                                mo.omega, mo.alpha, mo.gravity)
    res = jax.jit(sph.simulate, static_argnums=(3, 4))(par, sy, mo, 80, 10)  # 0.16 s: the water is over the rim
    st = res.state
    spilled = np.isfinite(np.asarray(st.spill_time))
    assert spilled.sum() > 0 and int(res.records.n_spilled[-1]) == spilled.sum()
    assert not np.any(np.asarray(st.active)[spilled])
    # body force -12 m/s^2 along x: the water leaves over the rim on the -x side
    x_sp = np.asarray(st.spill_pos)[spilled]
    assert np.all(x_sp[:, 0] < 0) and np.all(x_sp[:, 2] > 1.0 + cup.h_cup - dx)
    land = np.asarray(sph.landing_points(st))
    p0, v0 = x_sp, np.asarray(st.spill_vel)[spilled]
    tau = (v0[:, 2] + np.sqrt(v0[:, 2] ** 2 + 2 * 9.81 * p0[:, 2])) / 9.81
    np.testing.assert_allclose(land[spilled, :2], p0[:, :2] + v0[:, :2] * tau[:, None], rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(p0[:, 2] + v0[:, 2] * tau - 0.5 * 9.81 * tau**2, 0.0, atol=1e-4)
    assert np.all(np.isnan(land[~spilled]))


def test_adaptive_rebuild_keeps_every_neighbour_and_equals_rebuilding_every_step():
    """A 2-D column (dx = 5 mm) in a container accelerating at 60 m/s^2 reaches 2.5 m/s in
    400 steps, so particles move farther than half the skin within 10 steps: a fixed rebuild
    every 10 steps fails its own check (skin_ok False). The adaptive rebuild passes, rebuilds
    more than once but far less often than every step, and gives the same flow as a run that
    rebuilds before every step (positions within 1e-6 m = 0.02 % of dx, densities 1e-4)."""
    a = 0.05
    dx = a / 10
    par = sph.SPHParams(dx=dx, c0=10.0 * math.sqrt(2 * 9.81 * 2 * a), alpha=0.1)
    parts = geometry.box_particles_2d(4 * a, 2.5 * a, a, 2 * a, dx)
    sy = sph.make_system(parts, par, lower=(-4 * dx, -4 * dx), upper=(4 * a + 4 * dx, 2.6 * a))
    run = jax.jit(sph.simulate, static_argnums=(3, 4, 5))
    mo = motion.at_rest(2, acc=[-60.0, 0.0])
    fixed = run(par, sy, mo, 40, 10, 10)
    adaptive = run(par, sy, mo, 40, 10, None)
    every = run(par, sy, mo, 40, 10, 1)
    assert not bool(fixed.skin_ok)
    assert bool(adaptive.skin_ok) and bool(every.skin_ok)
    assert not bool(jnp.any(adaptive.records.overflow)) and not bool(jnp.any(every.records.overflow))
    n_adaptive = int(adaptive.n_rebuilds)
    assert 5 < n_adaptive < 200 and int(every.n_rebuilds) == 400
    assert int(jnp.sum(adaptive.records.rebuilds)) == n_adaptive - 1  # the first build is before block 0
    assert float(adaptive.records.v_max[-1]) > 2.0
    np.testing.assert_allclose(np.asarray(adaptive.state.x), np.asarray(every.state.x), rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(adaptive.state.rho), np.asarray(every.state.rho), rtol=1e-4)


def test_vmap_over_fillings_equals_single_runs():
    """Fillings padded to one particle count, run as one stacked batch (and under vmap), give
    the single runs' results."""
    cup = geometry.ConicalCup(0.01, 0.012, 0.02)
    dx = 0.0025
    par = sph.SPHParams(dx=dx, c0=6.0, alpha=0.1)
    fills = [0.006, 0.01]
    stacked, counts = validation.stack_fillings(cup, fills, dx, par, upper_z=0.03)
    mo = validation.pulse_motion(2.0, 0.02, 0.1)
    run = jax.jit(sph.simulate, static_argnums=(3, 4))
    vmapped = jax.jit(jax.vmap(sph.simulate, (None, 0, None, None, None)), static_argnums=(3, 4))(par, stacked, mo, 6, 5)
    batched = run(par, stacked, mo, 6, 5)
    assert batched.state.x.shape == vmapped.state.x.shape and batched.dt.shape == (2,)
    assert np.all(np.asarray(batched.skin_ok))
    for i in range(2):
        one = jax.tree_util.tree_map(lambda a, i=i: a[i], stacked)
        single = run(par, one, mo, 6, 5)
        for res in (batched, vmapped):
            np.testing.assert_allclose(np.asarray(res.records.com[i]), np.asarray(single.records.com), atol=2e-6)
            np.testing.assert_allclose(np.asarray(res.state.x[i]), np.asarray(single.state.x), atol=2e-6)
        assert int(jnp.sum(one.fluid_on)) == counts[i]


def test_bad_fill_height_is_a_clear_error():
    with pytest.raises(ValueError, match="filling height"):
        geometry.cup_fluid(geometry.PAPER_CUP, 0.1, 0.003)


def _block_2d(dx, n, spacing, x0=0.0):
    g = np.arange(n) * spacing * dx + 0.5 * dx
    return np.stack(np.meshgrid(g + x0, g, indexing="ij"), -1).reshape(-1, 2)


def test_fluid_leaving_the_grid_box_is_lost_not_piled_into_edge_cells():
    """A 2-D block of 100 particles (dx = 5 mm) falls freely at 100 m/s^2 out of the bottom
    of the grid's box. Each particle is removed when it crosses the box (lost_time = the
    free-fall time sqrt(2 (y0 - y_box) / 100) within 1 %), is not counted as a spill, and no
    list overflows and no list is built once all are gone. Kept and clipped into the bottom
    row of cells (about 25 particles per cell against 21 slots), they overflowed it."""
    dx = 0.005
    fluid = _block_2d(dx, 10, 1.0)
    wall = np.column_stack([np.full(6, 0.2), np.arange(6) * dx])  # a few walls, far away
    par = sph.SPHParams(dx=dx, c0=10.0, alpha=0.1)
    sy = sph.make_system(geometry.Particles(fluid, wall, 1000.0 * dx * dx, dx), par, lower=(-0.02, -0.02),
                         upper=(0.25, 0.08), gravity=0.0)  # at rest density: no pressure in free fall
    res = jax.jit(sph.simulate, static_argnums=(3, 4))(par, sy, motion.at_rest(2, gravity=[0.0, -100.0]), 40, 10)
    lost = np.asarray(res.state.lost_time)[:100]
    assert np.all(np.isfinite(lost)) and not np.any(np.asarray(res.state.active)[:100])
    assert int(res.records.n_lost[-1]) == 100 and int(res.records.n_spilled[-1]) == 0
    t_fall = np.sqrt(2.0 * (fluid[:, 1] + 0.02) / 100.0)
    np.testing.assert_allclose(lost, t_fall, rtol=0.01)
    assert not bool(jnp.any(res.records.overflow))
    assert int(res.records.rebuilds[-1]) == 0


def test_overflow_and_needed_sizes_are_reported_per_member_of_a_stack():
    """Two 2-D systems stacked: one on the lattice, one with the same 100 particles packed at
    half the spacing (4x the number density, more neighbours than a list holds). Only the
    packed one reports overflow, and the needed list length (Records.peak; cells large enough
    for it to be exact) equals the brute-force largest neighbour count within 2h + skin."""
    dx = 0.005
    wall = np.column_stack([np.full(6, 0.2), np.arange(6) * dx])
    par = sph.SPHParams(dx=dx, c0=10.0, alpha=0.1)
    blocks = [_block_2d(dx, 10, 1.0), _block_2d(dx, 10, 0.5, x0=0.01)]
    systems = [sph.make_system(geometry.Particles(f, wall, 1000.0 * dx * dx, dx), par, lower=(-0.02, -0.02),
                               upper=(0.25, 0.08), fill_height=0.05, max_per_cell=200) for f in blocks]
    res = jax.jit(sph.simulate, static_argnums=(3, 4))(par, sph.stack_systems(systems), motion.at_rest(2), 1, 1)
    over = np.asarray(res.records.overflow)[:, 0]
    assert not over[0] and over[1]
    radius = 2.0 * float(par.h) * (1.0 + par.skin)
    for i, f in enumerate(blocks):
        x = np.concatenate([f, wall])
        dist = np.linalg.norm(f[:, None] - x[None], axis=-1)
        brute = int(((dist < radius).sum(axis=1) - 1).max())  # itself excluded
        assert int(np.asarray(res.records.peak)[i, 0, 0]) == brute
    assert brute > systems[1].grid.max_neighbors
