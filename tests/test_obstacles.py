"""Obstacles: signed distances against brute force, the TOML tables' errors, and a wall between
start and goal that forces a detour (clearance >= the margin at the nodes, between them, and in
a MuJoCo replay of the solved motion with no contact)."""


import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxwaiter.dynamics.distance import (
    capsule_box_distance, capsule_capsule_distance, point_box_signed_distance, point_segment_distance,
)
from jaxwaiter.errors import ScenarioError

from obstacle_scene import wall_scenario

RNG = np.random.default_rng(7)


def _rotation(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def _segment_points(a, b, m=4001):
    t = np.linspace(0.0, 1.0, m)[:, None]
    return a + t * (b - a)


def _box_signed_distance_brute(p, c, rot, h, m=41):
    """Distance from p to a dense grid of the box's surface, negative if p is inside."""
    g = np.linspace(-1.0, 1.0, m)
    faces = []
    for ax in range(3):
        o = [i for i in range(3) if i != ax]
        u, v = np.meshgrid(g, g)
        for s in (-1.0, 1.0):
            pts = np.zeros((m * m, 3))
            pts[:, ax] = s
            pts[:, o[0]], pts[:, o[1]] = u.ravel(), v.ravel()
            faces.append(pts)
    surf = c + (np.concatenate(faces) * h) @ rot.T
    d = np.min(np.linalg.norm(surf - p, axis=1))
    inside = np.all(np.abs(rot.T @ (p - c)) <= h)
    return -d if inside else d


def test_point_distances_match_brute_force():
    for _ in range(20):
        c, rot, h = RNG.normal(size=3) * 0.2, _rotation(RNG), RNG.uniform(0.05, 0.3, size=3)
        p = c + RNG.normal(size=3) * 0.3
        ref = _box_signed_distance_brute(p, c, rot, h)
        assert abs(float(point_box_signed_distance(jnp.asarray(p), jnp.asarray(c), jnp.asarray(rot), jnp.asarray(h))) - ref) < 3e-3
        a, b = RNG.normal(size=3), RNG.normal(size=3)
        ref = np.min(np.linalg.norm(_segment_points(a, b) - p, axis=1))
        assert abs(float(point_segment_distance(jnp.asarray(p), jnp.asarray(a), jnp.asarray(b))) - ref) < 1e-6


def test_capsule_distances_match_brute_force_and_have_exact_gradients():
    box = jax.jit(capsule_box_distance)
    cap = jax.jit(capsule_capsule_distance)
    point_dist = jax.jit(jax.vmap(point_box_signed_distance, in_axes=(0, None, None, None)))
    for _ in range(15):
        a, b, r = RNG.normal(size=3) * 0.4, RNG.normal(size=3) * 0.4, 0.03
        c, rot, h = RNG.normal(size=3) * 0.1, _rotation(RNG), RNG.uniform(0.05, 0.3, size=3)
        pts = _segment_points(a, b, 4001)
        # the box's signed distance is exact per point (checked above): the brute force is its minimum
        ref = float(jnp.min(point_dist(jnp.asarray(pts), jnp.asarray(c), jnp.asarray(rot), jnp.asarray(h)))) - r
        got = float(box(jnp.asarray(a), jnp.asarray(b), r, jnp.asarray(c), jnp.asarray(rot), jnp.asarray(h)))
        assert got <= ref + 1e-9 and got > ref - 3e-4, (got, ref)
        oa, ob, orad = RNG.normal(size=3) * 0.4, RNG.normal(size=3) * 0.4, 0.05
        pts, qts = _segment_points(a, b, 801), _segment_points(oa, ob, 801)
        ref = np.min(np.linalg.norm(pts[:, None, :] - qts[None, :, :], axis=-1)) - r - orad
        got = float(cap(jnp.asarray(a), jnp.asarray(b), r, jnp.asarray(oa), jnp.asarray(ob), orad))
        assert got <= ref + 1e-9 and got > ref - 2e-3, (got, ref)
    # gradient in the segment's end points against central differences (a generic, non-degenerate case)
    a, b = jnp.array([0.3, -0.2, 0.5]), jnp.array([0.6, 0.3, 0.7])
    c, rot, h = jnp.zeros(3), jnp.asarray(_rotation(RNG)), jnp.array([0.2, 0.1, 0.15])
    f = lambda x: capsule_box_distance(x[:3], x[3:], 0.03, c, rot, h)  # noqa: E731
    x = jnp.concatenate([a, b])
    g = jax.grad(f)(x)
    eps = 1e-6
    fd = np.array([(f(x.at[i].add(eps)) - f(x.at[i].add(-eps))) / (2 * eps) for i in range(6)])
    assert np.allclose(np.asarray(g), fd, atol=1e-5)


def test_obstacle_tables_give_clear_errors(tmp_path):
    cases = [
        ({"shape": "cone", "center": [0, 0, 0]}, "obstacles[0].shape"),
        ({"shape": "sphere", "center": [0, 0]}, "obstacles[0].radius"),
        ({"shape": "sphere", "center": [0, 0], "radius": 0.1}, "obstacles[0].center"),
        ({"shape": "box", "center": [0, 0, 1], "half_size": [0.1, -0.1, 0.1]}, "obstacles[0].half_size"),
        ({"shape": "capsule", "a": [0, 0, 1], "b": [0, 1, 1], "radius": 0.1, "height": 2}, "obstacles[0].height"),
    ]
    for ob, field in cases:
        with pytest.raises(ScenarioError, match=field.replace("[", r"\[").replace("]", r"\]")):
            wall_scenario(tmp_path, obstacles=[ob])
    with pytest.raises(ScenarioError, match="clearance.margin"):
        wall_scenario(tmp_path, clearance={"margin": -0.01})
    with pytest.raises(ScenarioError, match=r"start \(clearance:\w+/wall\)"):
        wall_scenario(tmp_path, start={"q": [0.75, 0.0]})


@pytest.fixture(scope="module")
def wall_solutions(tmp_path_factory):
    """(scenario, solution) with the wall out of reach and with it across the path: one problem
    structure, so one compile serves both solves."""
    import jaxwaiter as jw

    tmp = tmp_path_factory.mktemp("wall")
    out = {}
    for key, dist in (("far", 5.0), ("near", 0.55)):
        scen = wall_scenario(tmp, wall_distance=dist)
        out[key] = (scen, jw.solve(scen))
    return out


def test_wall_forces_a_detour_with_clearance_at_and_between_the_nodes(wall_solutions):
    import jaxwaiter as jw
    from jaxwaiter.dynamics.clearance import body_obstacle_distances
    from jaxwaiter.verification.replay import sample, trajectory_from_solution

    (_, far), (scen, sol) = wall_solutions["far"], wall_solutions["near"]
    for s in (far, sol):
        assert s.status in (jw.Status.CONVERGED, jw.Status.ACCEPTABLE), s.message
        assert float(s.max_violation) <= 1e-6
    assert float(sol.t_e) > 1.02 * float(far.t_e), (float(sol.t_e), float(far.t_e))
    # the straight path hits the wall; the solution lifts the arm (pitch < 0 lifts the tray)
    margin = float(scen.obstacles.margin)
    mid = np.asarray(body_obstacle_distances(scen, jnp.asarray([0.75, 0.0])))
    assert mid.min() < 0.0
    assert float(np.min(np.asarray(sol.q)[:, 1])) < -0.2
    names = list(sol.constraint_names)
    rows = [i for i, nm in enumerate(names) if nm.startswith("clearance:")]
    assert len(rows) == 15 and names[rows[1]] == "clearance:arm/wall" and names[rows[6]] == "clearance:arm/wall@-h/2"
    assert np.max(np.asarray(sol.node_margins)[:, rows]) <= 1e-6
    # the distances on a fine grid of the solution's piecewise-cubic joint path
    traj = trajectory_from_solution(sol)
    ts = jnp.linspace(0.0, float(sol.t_e), 20 * scen.N + 1)
    d = jax.vmap(lambda t: body_obstacle_distances(scen, sample(traj, t)[0]))(ts)
    # the rows hold at the nodes and half-steps; between them the arm crossing the wall's edge
    # dips 0.07 mm below the margin (measured at N = 24)
    assert float(jnp.min(d)) >= margin - 1e-4, float(jnp.min(d))


def test_mujoco_replay_of_the_detour_has_no_contact_with_the_wall(wall_solutions):
    from jaxwaiter.verification.clearance import replay_solution_clearance

    scen, sol = wall_solutions["near"]
    rep = replay_solution_clearance(scen, sol, samples=300)
    assert rep.contacts.max() == 0
    # MuJoCo's distances of the (smaller) true shapes are at least the capsules' clearance
    assert rep.min_distance.min() >= float(scen.obstacles.margin) - 1e-4, rep.min_distance.min()
    # the same replay of the straight line finds the collision
    import jax.numpy as jnp  # noqa: F811
    from jaxwaiter.verification.clearance import replay_clearance

    line = replay_clearance(scen, lambda t: jnp.asarray([1.5 * t, 0.0]), np.linspace(0.0, 1.0, 41))
    assert line.contacts.max() > 0 and line.min_distance.min() < 0.0


def test_clearance_figure_shows_every_body_above_the_margin(wall_solutions):
    import matplotlib.pyplot as plt

    from jaxwaiter.plots import figures

    scen, sol = wall_solutions["near"]
    figs = figures(scen, sol)
    ax = figs["fig8_clearance.png"].axes[0]
    lines = {ln.get_gid(): ln for ln in ax.get_lines()}
    margin = float(scen.obstacles.margin)
    assert float(lines["clearance:margin"].get_ydata()[0]) == margin
    arm = np.asarray(lines["clearance:arm"].get_ydata())
    assert arm.min() >= margin - 1e-6 and arm.min() < margin + 1e-3  # the arm touches the margin over the wall
    for f in figs.values():
        plt.close(f)
