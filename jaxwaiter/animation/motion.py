"""What a frame shows: the arm's joint chain, the tray and the cups at the frame times.

Shapes (F frames, n joints, k cups, P = n + 3 chain points): ``chain`` [F, P, 3] world points
(the first joint's foot on the ground z = 0, every joint centre, the flange, the tray origin);
``tray_rot`` [F, 3, 3], ``tray_pos`` [F, 3] (world <- tray frame E); ``cup_com`` [F, k, 3]
and ``cup_rot`` [F, k, 3, 3] (world pose of each cup's centre of mass, axes those of frame E
at rest). Without a replay the cups move with the tray; with one they are MuJoCo's free cups
(verification scene and replay, jaxwaiter.verification), and on a flexible arm (a scenario's
``[compliance]`` table) the arm is drawn at its simulated link angles
(``verification.compliant``). ``obstacles``: the scenario's static
obstacles (``[[obstacles]]``) as drawn primitives, world frame.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from .options import AnimationOptions


@dataclasses.dataclass(frozen=True)
class ObstacleGeom:
    """One static obstacle as a drawn primitive (world frame, m)."""

    name: str
    """The obstacle's name in the scenario."""
    kind: str
    """'sphere', 'capsule' (its axis the local z) or 'box'."""
    size: np.ndarray
    """[3] sphere: (radius, 0, 0); capsule: (radius, half length of the segment, 0); box: half sides."""
    pos: np.ndarray
    """[3] centre."""
    rot: np.ndarray
    """[3, 3] orientation (world <- local axes)."""

    def extent(self) -> np.ndarray:
        """[8, 3] corners of a box around the primitive."""
        r, h = float(self.size[0]), float(self.size[1])
        half = {"sphere": np.array([r, r, r]), "capsule": np.array([r, r, h + r])}.get(self.kind, np.asarray(self.size, float))
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
        return self.pos + (signs * half) @ self.rot.T


def _axis_frame(d: np.ndarray) -> np.ndarray:
    """[3, 3] a rotation whose z axis is the unit vector d."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, d)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(d, x), d], axis=1)


def obstacle_geoms(obstacles) -> tuple[ObstacleGeom, ...]:
    """The drawn primitives of a scenario's ``Obstacles`` (None: none)."""
    if obstacles is None:
        return ()
    out = []
    for i, name in enumerate(obstacles.cap_names):
        a, b = np.asarray(obstacles.cap_a[i], float), np.asarray(obstacles.cap_b[i], float)
        r, length = float(obstacles.cap_radius[i]), float(np.linalg.norm(b - a))
        if obstacles.cap_shapes[i] == "sphere" or length < 1e-9:
            out.append(ObstacleGeom(name, "sphere", np.array([r, 0.0, 0.0]), a, np.eye(3)))
        else:
            out.append(ObstacleGeom(name, "capsule", np.array([r, length / 2, 0.0]), (a + b) / 2, _axis_frame((b - a) / length)))
    for i, name in enumerate(obstacles.box_names):
        out.append(ObstacleGeom(name, "box", np.asarray(obstacles.box_half[i], float), np.asarray(obstacles.box_center[i], float),
                                np.asarray(obstacles.box_rot[i], float)))
    return tuple(out)


@dataclasses.dataclass(frozen=True)
class Motion:
    """Poses of everything drawn, per frame (world frame, m)."""

    time: np.ndarray
    """[F] trajectory time of each frame (s); negative while settling before a replay."""
    chain: np.ndarray
    """[F, P, 3] joint chain: ground point, joint centres, flange, tray origin."""
    tray_rot: np.ndarray
    """[F, 3, 3] tray frame E orientation (world <- E)."""
    tray_pos: np.ndarray
    """[F, 3] tray frame E origin."""
    tray_corners: np.ndarray
    """[4, 3] corners of the drawn tray rectangle in frame E (on the surface z = 0)."""
    cup_com: np.ndarray
    """[F, k, 3] centre of mass of each cup."""
    cup_rot: np.ndarray
    """[F, k, 3, 3] orientation of each cup."""
    cup_radius: np.ndarray
    """[k] footprint radius r0 (the drawn cup's radius)."""
    cup_com_height: np.ndarray
    """[k] centre-of-mass height h_c (the drawn cup is 2 h_c tall)."""
    obstacles: tuple = ()
    """The static obstacles (``ObstacleGeom``), drawn in every frame."""


def scene_points(m: Motion) -> np.ndarray:
    """[F (P + 4) + 8 o, 3] the joint chain and the tray corners of every frame and the corners
    around each obstacle: what a view must show (cups of a replay may fall off the tray and out
    of the picture)."""
    tray = m.tray_pos[:, None, :] + np.einsum("fij,cj->fci", m.tray_rot, m.tray_corners)
    return np.concatenate([np.concatenate([m.chain, tray], axis=1).reshape(-1, 3), *(o.extent() for o in m.obstacles)])


def frame_times(t_e: float, opts: AnimationOptions) -> tuple[np.ndarray, float]:
    """(trajectory times [F] of the frames, playing time of the video in s)."""
    start, end = (-opts.settle, t_e + opts.tail) if opts.replay else (0.0, t_e)
    play = opts.duration if opts.duration is not None else end - start
    n = max(2, int(round(play * opts.fps)))
    return np.linspace(start, end, n), n / opts.fps


_CHUNK = 64
"""Frames per compiled batch of poses (one compilation per robot structure)."""


def _chain_at(robot, q):
    """(chain [P, 3], tray rot [3, 3], tray pos [3]) of the arm at joint angles q [n]."""
    import jax.numpy as jnp

    from ..dynamics.kinematics import ee_pose, link_poses, tray_pose

    poses = link_poses(robot, q)
    centres = poses.pos + jnp.einsum("nij,nj->ni", poses.rot, jnp.asarray(robot.joint_anchor))
    foot = jnp.concatenate([centres[0, :2], jnp.zeros(1, dtype=centres.dtype)])
    tray = tray_pose(robot, q)
    pts = jnp.concatenate([foot[None], centres, ee_pose(robot, q).pos[None], tray.pos[None]])
    return pts, tray.rot, tray.pos


@functools.cache
def _chain_program(of_trajectory: bool):
    """jit(vmap) of (robot, trajectory, times [_CHUNK]) (or (robot, q [_CHUNK, n])) -> (chain,
    tray rot, tray pos)."""
    import jax

    from ..verification.replay import sample

    if of_trajectory:
        return jax.jit(jax.vmap(lambda robot, traj, t: _chain_at(robot, sample(traj, t)[0]), in_axes=(None, None, 0)))
    return jax.jit(jax.vmap(_chain_at, in_axes=(None, 0)))


def _chunked(fn, rows: np.ndarray):
    """fn over ``rows`` [F, ...] in chunks of _CHUNK (the last padded): one program for any F."""
    import jax.numpy as jnp

    F = len(rows)
    pad = np.concatenate([rows, np.repeat(rows[-1:], (-F) % _CHUNK, axis=0)])
    parts = [fn(jnp.asarray(pad[c : c + _CHUNK])) for c in range(0, len(pad), _CHUNK)]
    return tuple(np.concatenate([np.asarray(p[i]) for p in parts])[:F] for i in range(3))


def _chain_poses(robot, traj, times: np.ndarray):
    """(chain [F, P, 3], tray rot [F, 3, 3], tray pos [F, 3]) at the trajectory times [F]."""
    return _chunked(lambda t: _chain_program(True)(robot, traj, t), np.asarray(times, dtype=float))


def _cup_poses(scene, qpos: np.ndarray):
    """(com [F, k, 3], rot [F, k, 3, 3]) of the scene's free cups in the MuJoCo states qpos [F, nq]."""
    from ..verification.metrics import quat_to_matrix

    com = np.stack([qpos[:, a : a + 3] for a in scene.cup_qpos], axis=1)
    return com, quat_to_matrix(np.stack([qpos[:, a + 3 : a + 7] for a in scene.cup_qpos], axis=1))


def flexible_replay_poses(scenario, solution, times: np.ndarray, settle: float, tail: float):
    """(chain, tray rot, tray pos, cup com, cup rot) at the trajectory times [F] of the replay on
    the flexible arm (``verification.compliant``: the links driven through the joint springs by
    the planned motor motion, free cups on the link-side tray, C MuJoCo)."""
    from ..verification.compliant import _replay_flexible

    r = _replay_flexible(scenario, solution, scenario.compliance, None, settle, tail)
    steps = np.clip(np.round((np.asarray(times, dtype=float) + settle) / r["dt"]).astype(int), 0, r["T"])
    chain, rot, pos = _chunked(lambda q: _chain_program(False)(scenario.robot, q), np.asarray(r["q_l"])[steps])
    return (chain, rot, pos) + _cup_poses(r["scene"], r["qpos"][0, steps])


def _tray_corners(scenario) -> np.ndarray:
    """Corners of the tray's extent in frame E; an unbounded side ends 5 cm beyond the cups."""
    ext = np.asarray(scenario.tray_extent, dtype=float)
    pos = np.asarray(scenario.cups.position, dtype=float).reshape(-1, 2) if scenario.n_cups else np.zeros((1, 2))
    r0 = float(np.max(np.asarray(scenario.cups.footprint_radius))) if scenario.n_cups else 0.1
    reach = np.max(np.abs(pos), axis=0) + r0 + 0.05
    x0, x1, y0, y1 = (v if abs(v) < 1e6 else np.sign(v) * reach[i // 2] for i, v in enumerate(ext))
    return np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])


def replay_cup_poses(scenario, solution, times: np.ndarray, settle: float, tail: float):
    """(com [F, k, 3], rot [F, k, 3, 3]) of MuJoCo's free cups at the trajectory times [F]
    (the verification scene and replay of the nominal case, C MuJoCo)."""
    from ..verification import cpu
    from ..verification import replay as rp
    from ..verification.scene import build_scene
    from ..verification.sweep import sweep_cases

    scene = build_scene(scenario)
    dt = scene.params.timestep
    traj = rp.trajectory_from_solution(solution)
    cases = sweep_cases(scenario, None)  # the scenario's own case
    T = rp.n_steps(traj, cases, dt, settle, tail)
    ctrl = rp.xfrc_controls(scene, rp.case_controls(scene, scenario, traj, cases, 0, T, settle)[None])
    qpos, _ = cpu.rollout(scene.model, rp.case_model_fields(scene, scenario, cases), rp.initial_qpos(scene, scenario, cases), ctrl, nthread=1)
    steps = np.clip(np.round((times + settle) / dt).astype(int), 0, T)
    return _cup_poses(scene, qpos[0, steps])


def motion(scenario, solution, times: np.ndarray, replay: bool = False, settle: float = 0.2, tail: float = 0.5,
           flexible: bool = False) -> Motion:
    """The ``Motion`` of a solution at the trajectory times [F] (s); ``flexible`` (with
    ``replay``, a scenario with a ``[compliance]`` table): the replay on the flexible arm."""
    from ..verification.replay import trajectory_from_solution

    k = scenario.n_cups
    r0 = np.asarray(scenario.cups.footprint_radius, dtype=float).reshape(k)
    h_c = np.asarray(scenario.cups.com_height, dtype=float).reshape(k)
    times = np.asarray(times, dtype=float)
    if replay and flexible:
        chain, rot, pos, com, cup_rot = flexible_replay_poses(scenario, solution, times, settle, tail)
    else:
        chain, rot, pos = _chain_poses(scenario.robot, trajectory_from_solution(solution), times)
        if replay and k:
            com, cup_rot = replay_cup_poses(scenario, solution, times, settle, tail)
        else:
            rest = np.concatenate([np.asarray(scenario.cups.position, dtype=float).reshape(k, 2), h_c[:, None]], axis=1)
            com = pos[:, None, :] + np.einsum("fij,kj->fki", rot, rest)
            cup_rot = np.repeat(rot[:, None], k, axis=1)
    return Motion(
        time=times, chain=chain, tray_rot=rot, tray_pos=pos, tray_corners=_tray_corners(scenario),
        cup_com=com, cup_rot=cup_rot, cup_radius=r0, cup_com_height=h_c, obstacles=obstacle_geoms(scenario.obstacles),
    )
