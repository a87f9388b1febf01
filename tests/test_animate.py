"""``jaxwaiter animate``: a short GIF from a solution.json (frame count, frames not blank and
showing the motion), the joint chain against C MuJoCo's joint anchors, the replay's cups
against the physics (they stay on the tray in a slow motion and slide off in a fast one), and
clear errors for .mp4 without ffmpeg and for a renderer that cannot open."""

import numpy as np
import pytest
from synthetic import synthetic_solution

from jaxwaiter._pytree import replace
from jaxwaiter.animation import AnimationOptions, animate
from jaxwaiter.animation import mujoco_render
from jaxwaiter.animation.motion import motion
from jaxwaiter.cli import main
from jaxwaiter.io import write_solution
from jaxwaiter.scenario.scenario import load_scenario

SMALL = ["--fps", "4", "--duration", "1.5", "--width", "200", "--height", "120"]


@pytest.fixture(scope="module")
def scen():
    return replace(load_scenario("paper"), N=20)


@pytest.fixture(scope="module")
def solution_json(scen, tmp_path_factory):
    out = tmp_path_factory.mktemp("solution")
    write_solution(scen, synthetic_solution(scen, t_e=1.5, N=20), str(out))
    return str(out / "solution.json")


def _frames(path):
    from PIL import Image

    with Image.open(path) as im:
        out = []
        for i in range(im.n_frames):
            im.seek(i)
            out.append(np.asarray(im.convert("RGB"), dtype=float))
    return out


def _check_clip(path, n):
    frames = _frames(path)
    assert len(frames) == n
    assert frames[0].shape == (120, 200, 3)
    body = [f[int(0.15 * f.shape[0]):] for f in frames]  # below the title / time stamp
    for f in body:
        assert f.std() > 10.0, "blank frame"
    # the arm moves: the picture (not only the time label) changes between frames
    assert np.abs(body[0] - body[len(body) // 2]).mean() > 0.5
    assert all(np.abs(a - b).max() > 0 for a, b in zip(frames[:-1], frames[1:]))


def test_cli_writes_a_gif_with_matplotlib(solution_json, tmp_path, capsys):
    out = tmp_path / "motion.gif"
    assert main(["animate", solution_json, "--out", str(out), "--backend", "matplotlib", *SMALL]) == 0
    assert "6 frames" in capsys.readouterr().out
    _check_clip(out, 6)


def test_mujoco_renderer_gif(scen, solution_json, tmp_path):
    from jaxwaiter.io import read_solution

    s, sol = read_solution(solution_json)
    try:
        res = animate(s, sol, str(tmp_path / "m.gif"), AnimationOptions(fps=4, duration=1.5, width=200, height=120, backend="mujoco"))
    except mujoco_render.RendererUnavailable as exc:
        pytest.skip(str(exc))
    assert res.backend == "mujoco" and res.frames == 6
    _check_clip(tmp_path / "m.gif", 6)


def test_no_opengl_falls_back_or_fails_clearly(solution_json, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MUJOCO_GL", "no-such-platform")
    monkeypatch.setattr(mujoco_render, "GL_PLATFORMS", ())
    out = tmp_path / "auto.gif"
    assert main(["animate", solution_json, "--out", str(out), "--backend", "auto", *SMALL]) == 0
    err = capsys.readouterr().err
    assert "no-such-platform" in err and "matplotlib" in err
    _check_clip(out, 6)
    assert main(["animate", solution_json, "--out", str(tmp_path / "m.gif"), "--backend", "mujoco", *SMALL]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("jaxwaiter: error: backend = 'mujoco' is unavailable") and len(err.splitlines()) == 1


def test_mp4_without_ffmpeg_is_a_one_line_error(solution_json, tmp_path, monkeypatch, capsys):
    import jaxwaiter.animation.video as video

    monkeypatch.setattr(video.shutil, "which", lambda name: None)
    assert main(["animate", solution_json, "--out", str(tmp_path / "m.mp4"), *SMALL]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "ffmpeg" in err and ".gif" in err
    assert not (tmp_path / "m.mp4").exists()


@pytest.mark.parametrize("argv, field", [(["--fps", "0"], "fps"), (["--width", "4"], "width"), (["--duration", "-1"], "duration")])
def test_bad_options_name_the_field(solution_json, tmp_path, capsys, argv, field):
    assert main(["animate", solution_json, "--out", str(tmp_path / "m.gif"), *argv]) == 2
    assert f"error: {field} = " in capsys.readouterr().err


def test_chain_matches_c_mujoco_joint_anchors(scen):
    """The drawn links join the joint centres that C MuJoCo computes from the robot file."""
    import mujoco

    sol = synthetic_solution(scen, t_e=1.5, N=20)
    times = np.array([0.0, 0.4, 0.9, 1.5])
    m = motion(scen, sol, times)
    model = mujoco.MjModel.from_xml_path(scen.robot.source)
    data = mujoco.MjData(model)
    from jaxwaiter.verification.replay import sample, trajectory_from_solution

    traj = trajectory_from_solution(sol)
    n = scen.robot.n_joints
    for f, t in enumerate(times):
        data.qpos[:] = np.asarray(sample(traj, t)[0])
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(m.chain[f, 1 : n + 1], data.xanchor[:n], atol=1e-9)
        np.testing.assert_allclose(m.chain[f, 0], [data.xanchor[0, 0], data.xanchor[0, 1], 0.0], atol=1e-9)


def test_replay_cups_stick_when_slow_and_slide_when_fast(scen):
    """With the replay the cups are MuJoCo's free cups: a 6 s motion needs at most a fifth of
    the friction (they stay within 1 mm of the tray-fixed pose), the 1.5 s one needs three times
    mu0 f_z (they leave it by centimetres)."""
    for t_e, stick in ((6.0, True), (1.5, False)):
        sol = synthetic_solution(scen, t_e=t_e, N=20)
        times = np.linspace(0.0, t_e + 0.3, 7)
        rigid = motion(scen, sol, times)
        sim = motion(scen, sol, times, replay=True)
        np.testing.assert_allclose(sim.chain, rigid.chain)
        dist = np.linalg.norm(sim.cup_com - rigid.cup_com, axis=-1).max()
        assert (dist < 1e-3) if stick else (dist > 0.02), (t_e, dist)


def test_mp4_through_ffmpeg(solution_json, tmp_path):
    import shutil
    import subprocess

    if shutil.which("ffmpeg") is None or shutil.which("ffprobe") is None:
        pytest.skip("ffmpeg is not installed")
    out = tmp_path / "m.mp4"
    assert main(["animate", solution_json, "--out", str(out), "--backend", "matplotlib", *SMALL]) == 0
    probe = subprocess.run(
        ["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0", "-show_entries", "stream=nb_read_frames,width,height",
         "-of", "csv=p=0", str(out)], capture_output=True, text=True, check=True,
    )
    assert probe.stdout.strip() == "200,120,6"


@pytest.fixture(scope="module")
def wall_motion(tmp_path_factory):
    """The obstacle test scene (its box wall, plus a capsule post and a sphere) along a
    synthetic motion, three frames."""
    from obstacle_scene import LIFTER, wall_dict

    from jaxwaiter.scenario.scenario import scenario_from_dict

    tmp = tmp_path_factory.mktemp("wall")
    (tmp / "lifter.urdf").write_text(LIFTER)
    d = wall_dict(N=12)
    d["obstacles"] += [{"name": "post", "shape": "capsule", "a": [0.2, -0.5, 0.0], "b": [0.2, -0.5, 0.4], "radius": 0.05},
                       {"name": "ball", "shape": "sphere", "center": [-0.4, 0.3, 0.3], "radius": 0.08}]
    scen = scenario_from_dict(d, base_dir=str(tmp), check_static=False)
    return scen, motion(scen, synthetic_solution(scen, t_e=2.0, N=12), np.linspace(0.0, 2.0, 3))


def test_matplotlib_draws_the_obstacles(wall_motion):
    """Each obstacle is one artist (gid obstacle:<name>) of the overview, whose polygons lie on
    the obstacle's surface: the box's corners, the capsule's points at its radius from the
    segment, the sphere's at its radius from the centre; the frame differs from the same frame
    without obstacles."""
    import dataclasses

    import matplotlib.pyplot as plt

    from jaxwaiter.animation import matplotlib_render as mr

    scen, m = wall_motion
    gen = mr.frames(m, 240, 160)
    first = next(gen)
    ax = plt.gcf().axes[0]
    gids = sorted(c.get_gid() for c in ax.collections if (c.get_gid() or "").startswith("obstacle:"))
    gen.close()
    assert gids == ["obstacle:ball", "obstacle:post", "obstacle:wall"]
    geoms = {o.name: o for o in m.obstacles}
    obs = scen.obstacles
    pts = np.concatenate(mr.obstacle_faces(geoms["wall"]))
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    corners = np.asarray(obs.box_center[0]) + (signs * np.asarray(obs.box_half[0])) @ np.asarray(obs.box_rot[0]).T
    assert np.allclose(np.unique(np.round(pts, 9), axis=0), np.unique(np.round(corners, 9), axis=0))
    a, b = np.array([0.2, -0.5, 0.0]), np.array([0.2, -0.5, 0.4])
    p = np.concatenate(mr.obstacle_faces(geoms["post"]))
    s = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    assert np.allclose(np.linalg.norm(p - (a + s[:, None] * (b - a)), axis=1), 0.05)
    assert np.ptp(p[:, 2]) == pytest.approx(0.5)  # the segment plus a radius at each end
    q = np.concatenate(mr.obstacle_faces(geoms["ball"]))
    assert np.allclose(np.linalg.norm(q - [-0.4, 0.3, 0.3], axis=1), 0.08)
    bare = next(mr.frames(dataclasses.replace(m, obstacles=()), 240, 160))
    assert np.mean(np.any(first != bare, axis=-1)) > 0.01


def test_mujoco_scene_draws_the_obstacles(wall_motion):
    """The worker's job holds the wall as a MuJoCo box of the obstacle's size, pose and colour
    (and the post and the ball as a capsule and a sphere); rendered, the frame has the
    obstacles' colour where the same frame without them has none."""
    import dataclasses

    import mujoco

    from jaxwaiter.animation.style import OBSTACLE_RGBA

    scen, m = wall_motion
    job = dict(zip((o.name for o in m.obstacles), mujoco_render.obstacle_job(m)))
    obs, g = scen.obstacles, mujoco.mjtGeom
    assert [int(job[k][0]) for k in ("wall", "post", "ball")] == [int(g.mjGEOM_BOX), int(g.mjGEOM_CAPSULE), int(g.mjGEOM_SPHERE)]
    box = job["wall"]
    assert np.allclose(box[1:4], np.asarray(obs.box_half[0])) and np.allclose(box[4:7], np.asarray(obs.box_center[0]))
    assert np.allclose(box[7:16].reshape(3, 3), np.asarray(obs.box_rot[0])) and np.allclose(box[16:], OBSTACLE_RGBA)
    post = job["post"]  # radius, half length; centre; the local z along the segment
    assert np.allclose(post[1:3], [0.05, 0.2]) and np.allclose(post[4:7], [0.2, -0.5, 0.2])
    assert np.allclose(post[7:16].reshape(3, 3)[:, 2], [0.0, 0.0, 1.0])
    try:
        with_wall = next(mujoco_render.frames(m, scen, 240, 160))
    except mujoco_render.RendererUnavailable as exc:
        pytest.skip(str(exc))
    bare = next(mujoco_render.frames(dataclasses.replace(m, obstacles=()), scen, 240, 160))
    changed = np.any(np.abs(with_wall.astype(int) - bare.astype(int)) > 20, axis=-1)
    assert np.mean(changed) > 0.01
    red_over_blue = with_wall[..., 0].astype(int) - with_wall[..., 2].astype(int)
    assert np.mean(red_over_blue[changed] > 30) > 0.5  # the terracotta wall, not the grey arm or floor
