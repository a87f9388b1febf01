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
