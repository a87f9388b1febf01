"""Scenario loading, validation errors (field, value, what is valid), IK, robot loading."""

import copy
import json
import tomllib

import numpy as np
import pytest

import jaxwaiter as jw
from jaxwaiter.errors import ModelError, ScenarioError
from jaxwaiter.scenario.scenario import builtin_scenario_path, scenario_from_dict, scenario_to_dict


@pytest.fixture(scope="module")
def paper_dict():
    with open(builtin_scenario_path("paper"), "rb") as fh:
        return tomllib.load(fh)


def _load(d):
    return scenario_from_dict(d, base_dir=".")


def test_paper_scenario_loads_with_the_papers_numbers():
    s = jw.load_scenario("paper")
    assert s.N == 150 and float(s.k) == 1e-6 and s.n_cups == 2
    np.testing.assert_allclose(s.cups.mass, [0.12, 0.12])
    np.testing.assert_allclose(s.cups.footprint_radius, [0.025, 0.025])
    np.testing.assert_allclose(s.cups.position, [[0.185, 0.075], [0.185, -0.075]])
    np.testing.assert_allclose(s.q0, [1.56, 0.57, -0.20, 0.0, -0.37, 0.0])
    np.testing.assert_allclose(s.qe, [-1.56, 0.57, -0.20, 0.0, -0.37, 0.0])
    keys = [k for k, _ in s.assumptions]
    assert "cups.mu0" in keys  # unpublished numbers are labelled


def _err(d, exc=ScenarioError):
    with pytest.raises(exc) as info:
        _load(d)
    return str(info.value)


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda d: d["robot"].update(ee_link="wrist"), ["ee_link", "wrist", "link_6"]),
        (lambda d: d["cups"][0].update(mass=-0.1), ["cups[0].mass", "-0.1", "positive"]),
        (lambda d: d["cups"][1].update(footprint_radius=0.0), ["cups[1].footprint_radius", "positive"]),
        (lambda d: d["cups"][0].update(mu0=0.0), ["cups[0].mu0", "positive"]),
        (lambda d: d["cups"][0].update(position=[0.1, 0.2, 0.3]), ["cups[0].position", "shape (2,)"]),
        (lambda d: d["cups"][0].update(position=[0.27, 0.0]), ["cups[0].position", "inside the tray extent"]),
        (lambda d: d["cups"][1].update(position=[0.19, 0.08]), ["cups[1].position", "overlapping"]),
        (lambda d: d["start"].update(q=[1.56, 0.57, -0.2, 0.0]), ["start.q", "shape (6,)"]),
        (lambda d: d["start"].update(q=[3.0, 0.57, -0.2, 0.0, -0.37, 0.0]), ["start.q[0]", "joint_1", "3.0", "joint limits"]),
        (lambda d: d["goal"].update(q=[-1.56, 0.57, -0.2, 0.0, -2.0, 0.0]), ["goal.q[4]", "joint_5", "joint limits"]),
        (lambda d: d["ocp"].update(N=1), ["ocp.N", "integer >= 2"]),
        (lambda d: d["ocp"].update(k=-1.0), ["ocp.k", ">= 0"]),
        (lambda d: d.update(cupz=[]), ["cupz", "unknown key"]),
        (lambda d: d["cups"][0].update(colour="red"), ["cups[0].colour", "unknown key"]),
        (lambda d: d["robot"].update(limits={"qd_max": [1, 2, 3]}), ["robot.limits.qd_max", "shape (6,)"]),
        (lambda d: d["robot"].update(limits={"tau_max": [1, 1, 1, 1, -1, 1]}), ["tau_max[4]", "joint_5", "positive"]),
    ],
)
def test_bad_input_names_field_value_and_what_is_valid(paper_dict, edit, words):
    d = copy.deepcopy(paper_dict)
    edit(d)
    exc = ModelError if "ee_link" in words else ScenarioError
    msg = _err(d, exc)
    for w in words:
        assert w in msg, (w, msg)


def test_start_where_a_cup_already_slips_is_rejected(paper_dict):
    d = copy.deepcopy(paper_dict)
    # tilt the tray by 0.4 rad with joint 5: tan(0.4) = 0.42 < mu0 = 0.5 still rests ...
    d["start"]["q"] = [1.56, 0.57, -0.20, 0.0, -0.37 + 0.4, 0.0]
    _load(d)
    # ... but with mu0 = 0.3 the cups slide off at rest
    for c in d["cups"]:
        c["mu0"] = 0.3
    msg = _err(d)
    assert "start" in msg and "slip" in msg and "cup1" in msg


def test_start_where_a_tall_cup_tips_is_rejected(paper_dict):
    d = copy.deepcopy(paper_dict)
    d["goal"]["q"] = [-1.56, 0.57, -0.20, 0.0, -0.37 + 0.5, 0.0]
    for c in d["cups"]:
        c["mu0"] = 1.5
        c["height"] = 0.2  # r0 / h_c = 0.25 < tan(0.5) = 0.55: tips over
    msg = _err(d)
    assert "goal" in msg and "tip" in msg


def test_not_a_robot_file(tmp_path):
    p = tmp_path / "notes.xml"
    p.write_text("<html><body>hello</body></html>")
    with pytest.raises(ModelError, match="root element <html>"):
        jw.load_robot(str(p))
    p2 = tmp_path / "garbage.urdf"
    p2.write_text("this is not xml")
    with pytest.raises(ModelError, match="not valid XML"):
        jw.load_robot(str(p2))
    with pytest.raises(ModelError, match="existing MJCF"):
        jw.load_robot(str(tmp_path / "missing.urdf"))


def test_mjcf_with_missing_mesh_file_says_which(tmp_path):
    p = tmp_path / "arm.xml"
    p.write_text(
        """<mujoco><asset><mesh name="m" file="nowhere/link.stl"/></asset><worldbody>
        <body name="l1"><joint name="j1" axis="0 0 1"/><geom type="mesh" mesh="m"/></body></worldbody></mujoco>"""
    )
    with pytest.raises(ModelError, match="link.stl"):
        jw.load_robot(str(p))


def test_urdf_with_missing_meshes_loads_and_locked_side_branch_is_lumped(tmp_path):
    """A side branch (a 'camera' on a prismatic slide off the chain) is locked at its reference
    and its mass lumped into the link it hangs on; the total mass is conserved."""
    urdf = """<robot name="arm">
      <link name="base"/>
      <link name="l1"><inertial><origin xyz="0 0 0.1"/><mass value="2"/><inertia ixx="0.1" iyy="0.1" izz="0.05" ixy="0" ixz="0" iyz="0"/></inertial>
        <visual><geometry><mesh filename="package://missing/l1.stl"/></geometry></visual>
        <collision><geometry><mesh filename="package://missing/l1_c.stl"/></geometry></collision></link>
      <link name="cam"><inertial><origin xyz="0.05 0 0"/><mass value="0.5"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <link name="l2"><inertial><origin xyz="0.2 0 0"/><mass value="1"/><inertia ixx="0.01" iyy="0.02" izz="0.02" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <link name="tool"/>
      <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
      <joint name="cam_slide" type="prismatic"><parent link="l1"/><child link="cam"/><origin xyz="0 0.1 0.2"/><axis xyz="1 0 0"/><limit lower="0" upper="0.1" effort="5" velocity="1"/></joint>
      <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.4"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="30" velocity="3"/><dynamics damping="0.4" friction="1.5"/></joint>
      <joint name="tool_fixed" type="fixed"><parent link="l2"/><child link="tool"/><origin xyz="0.4 0 0"/></joint>
    </robot>"""
    p = tmp_path / "arm.urdf"
    p.write_text(urdf)
    r = jw.load_robot(str(p), ee_link="tool")
    assert r.joint_names == ("j1", "j2")
    np.testing.assert_allclose(r.mass, [2.5, 1.0])
    np.testing.assert_allclose(r.com[0], (2 * np.array([0, 0, 0.1]) + 0.5 * np.array([0.05, 0.1, 0.2])) / 2.5)
    np.testing.assert_allclose(r.qd_max, [2.0, 3.0])
    np.testing.assert_allclose(r.tau_max, [50.0, 30.0])
    np.testing.assert_allclose(r.damping, [0.0, 0.4])
    np.testing.assert_allclose(r.coulomb, [0.0, 1.5])
    np.testing.assert_allclose(r.ee_pos, [0.4, 0, 0])
    with pytest.raises(ModelError, match="several leaves"):
        jw.load_robot(str(p))


def test_ik_start_and_goal_from_tray_pose(paper_dict):
    """Start and goal given as tray position + Cardan angles reproduce the joint values."""
    s_joint = _load(paper_dict)
    r = s_joint.robot
    d = copy.deepcopy(paper_dict)
    for key, q in (("start", s_joint.q0), ("goal", s_joint.qe)):
        pose = jw.tray_pose(r, q)
        from jaxwaiter.dynamics.spatial import matrix_to_cardan

        d[key] = {
            "position": np.asarray(pose.pos).tolist(),
            "cardan": np.asarray(matrix_to_cardan(pose.rot)).tolist(),
            "q_guess": (np.asarray(q) + np.array([0.1, -0.1, 0.1, 0.05, 0.1, -0.05])).tolist(),
        }
    s_ik = _load(d)
    for q_ik, q in ((s_ik.q0, s_joint.q0), (s_ik.qe, s_joint.qe)):
        p1, p2 = jw.tray_pose(r, q_ik), jw.tray_pose(r, q)
        np.testing.assert_allclose(p1.pos, p2.pos, atol=1e-10)
        np.testing.assert_allclose(p1.rot, p2.rot, atol=1e-10)


def test_unreachable_tray_pose_is_a_clear_error(paper_dict):
    d = copy.deepcopy(paper_dict)
    d["start"] = {"position": [5.0, 0.0, 1.0], "cardan": [0.0, 0.0, 0.0]}
    msg = _err(d)
    assert "start.position/cardan" in msg and "inverse kinematics" in msg


def test_show_json_has_every_number(paper_dict):
    s = _load(paper_dict)
    d = json.loads(json.dumps(scenario_to_dict(s)))
    assert d["ocp"] == {"N": 150, "k": 1e-6, "contact_model": "coupled", "slip_twist_coupling": 1.0}
    assert len(d["robot"]["tau_max"]) == 6 and d["robot"]["file"].endswith("rx160.xml")
    assert d["cups"][0]["mu0"] == 0.5
    np.testing.assert_allclose(d["robot"]["mass"], np.asarray(s.robot.mass))


# --- robot file paths --------------------------------------------------------------------

TWO_JOINT_URDF = """<robot name="{name}">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.1"/><mass value="2"/><inertia ixx="0.1" iyy="0.1" izz="0.05" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.2 0 0"/><mass value="1"/><inertia ixx="0.01" iyy="0.02" izz="0.02" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.4"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="30" velocity="3"/></joint>
  <joint name="tool_fixed" type="fixed"><parent link="l2"/><child link="tool"/><origin xyz="0.4 0 0"/></joint>
</robot>"""

ONE_JOINT_URDF = """<robot name="decoy">
  <link name="base"/>
  <link name="tool"><inertial><origin xyz="0 0 0.1"/><mass value="7"/><inertia ixx="0.1" iyy="0.1" izz="0.05" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="tool"/><origin xyz="0 0 0.3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
</robot>"""

TWO_JOINT_TOML = """[robot]
file = "robots/arm.urdf"
ee_link = "tool"
[start]
q = [0.0, 0.0]
[goal]
q = [1.0, 0.5]
"""


def _decoy_layout(tmp_path):
    """scen/robots/arm.urdf (two joints) beside scen/s.toml, and a decoy cwd/robots/arm.urdf
    (one joint) at the same relative path from the working directory cwd."""
    scen, cwd = tmp_path / "scen", tmp_path / "cwd"
    (scen / "robots").mkdir(parents=True)
    (cwd / "robots").mkdir(parents=True)
    (scen / "robots" / "arm.urdf").write_text(TWO_JOINT_URDF.format(name="arm"))
    (cwd / "robots" / "arm.urdf").write_text(ONE_JOINT_URDF)
    (scen / "s.toml").write_text(TWO_JOINT_TOML)
    return scen, cwd


def test_relative_robot_file_is_relative_to_the_scenario_folder_never_the_cwd(tmp_path, monkeypatch):
    scen, cwd = _decoy_layout(tmp_path)
    monkeypatch.chdir(cwd)
    s = jw.load_scenario(str(scen / "s.toml"))
    assert s.robot.n_joints == 2 and s.robot.source == str((scen / "robots" / "arm.urdf").resolve())
    # without the scenario's own robot file the decoy in the working directory is not taken
    (scen / "robots" / "arm.urdf").unlink()
    with pytest.raises(ScenarioError) as info:
        jw.load_scenario(str(scen / "s.toml"))
    msg = str(info.value)
    assert "robot.file" in msg and "robots/arm.urdf" in msg and str(scen / "robots" / "arm.urdf") in msg and "s.toml" in msg


# --- [tray] --------------------------------------------------------------------------------

TRAY_CASES = [("ur5e", "flange"), ("panda", "tray"), ("rx160", "tray")]


def _tray_table():
    inertia = [[0.004, 0.0004, -0.0003], [0.0004, 0.006, 0.0002], [-0.0003, 0.0002, 0.009]]
    return {"pose": {"xyz": [0.01, -0.02, 0.03], "rpy": [0.1, -0.2, 0.4]}, "surface_height": 0.012,
            "mass": 0.9, "com": [0.08, 0.01, 0.004], "inertia": inertia, "extent": [-0.1, 0.25, -0.15, 0.15]}


def _tray_scenario(name, ee, tray, rng):
    r = jw.load_robot(name, ee_link=ee)
    lo = np.where(np.isfinite(r.q_min), r.q_min, -3.0)
    hi = np.where(np.isfinite(r.q_max), r.q_max, 3.0)
    q = rng.uniform(np.maximum(lo, -3.0), np.minimum(hi, 3.0)) * 0.5
    d = {"robot": {"file": name, "ee_link": ee}, "tray": tray, "start": {"q": q.tolist()}, "goal": {"q": q.tolist()}}
    return scenario_from_dict(d, base_dir=".")


def _mj_with_tray(robot_name, ee, tray):
    """MuJoCo model of the robot file with the tray a body welded to the EE link at tray.pose:
    explicit inertia, or a box geom of tray.size whose inertia MuJoCo computes itself; a site
    on the tray surface."""
    import mujoco

    from jaxwaiter.model.loader import builtin_robot_path, model_spec, rpy_to_matrix

    spec = model_spec(builtin_robot_path(robot_name))
    body = spec.body(ee).add_body(name="user_tray")
    body.pos = tray["pose"]["xyz"]
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rpy_to_matrix(tray["pose"]["rpy"]).flatten())
    body.quat = quat
    if "size" in tray:
        spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_AUTO
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=np.asarray(tray["size"]) / 2, pos=tray["com"], mass=tray["mass"])
    else:
        body.ipos = tray["com"]
        body.iquat = [1.0, 0.0, 0.0, 0.0]
        body.mass = tray["mass"]
        body.fullinertia = np.asarray(tray["inertia"])[[0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]]
        body.explicitinertial = True
    body.add_site(name="surface", pos=[0.0, 0.0, tray["surface_height"]])
    model = spec.compile()
    model.dof_frictionloss[:] = 0.0
    return model


@pytest.mark.parametrize("name, ee", TRAY_CASES, ids=[c[0] for c in TRAY_CASES])
@pytest.mark.parametrize("shape", ["inertia", "box"])
def test_tray_body_enters_the_motor_torques_like_a_welded_body_in_mujoco(name, ee, shape):
    """[tray] mass, centre of mass and inertia (3x3, or that of a box of size) at tray.pose on
    the EE link: jaxwaiter's torques equal mj_inverse on the robot file with the tray welded to
    the EE link, and the tray surface frame E is MuJoCo's site at surface_height above T."""
    import jax
    import jax.numpy as jnp
    import mujoco
    from mujoco_oracle import dof_indices, qpos_indices

    from jaxwaiter._pytree import replace

    tray = _tray_table()
    if shape == "box":
        del tray["inertia"]
        tray["size"] = [0.3, 0.24, 0.012]
    rng = np.random.default_rng(5)
    robot = _tray_scenario(name, ee, tray, rng).robot
    robot = replace(robot, coulomb=jnp.zeros(robot.n_joints))
    bare = replace(jw.load_robot(name, ee_link=ee), coulomb=jnp.zeros(robot.n_joints))
    model = _mj_with_tray(name, ee, tray)
    qi, di = qpos_indices(model, robot), dof_indices(model, robot)
    f = jax.jit(jw.inverse_dynamics)
    d = mujoco.MjData(model)
    for _ in range(4):
        q, qd, qdd = (rng.uniform(-1.5, 1.5, robot.n_joints) for _ in range(3))
        q = np.clip(q, np.asarray(robot.q_min), np.asarray(robot.q_max))
        d.qpos[:], d.qvel[:], d.qacc[:] = model.qpos0, 0.0, 0.0
        d.qpos[qi], d.qvel[di], d.qacc[di] = q, qd, qdd
        mujoco.mj_inverse(model, d)
        ref = d.qfrc_inverse[di]
        tau = np.asarray(f(robot, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd)))
        np.testing.assert_allclose(tau, ref, rtol=1e-9, atol=1e-9 * max(1.0, np.max(np.abs(ref))))
        # the tray's torques are not negligible: a bug that drops it would fail
        tau_bare = np.asarray(f(bare, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd)))
        assert np.max(np.abs(tau_bare - ref)) > 1e-3
        mujoco.mj_kinematics(model, d)
        pose = jw.tray_pose(robot, jnp.asarray(q))
        np.testing.assert_allclose(np.asarray(pose.pos), d.site("surface").xpos, atol=1e-12)
        np.testing.assert_allclose(np.asarray(pose.rot), d.site("surface").xmat.reshape(3, 3), atol=1e-12)


def test_tray_defaults_box_below_the_surface_and_legacy_tray_offset(paper_dict):
    """Without com, a box tray's centre is half its thickness below the surface, above T; the
    surface defaults to the box's top. [robot] tray_offset places T like tray.pose."""
    from jaxwaiter.scenario.tray import box_inertia, parse_tray

    t = parse_tray({"mass": 1.2, "size": [0.3, 0.2, 0.02], "pose": {"xyz": [0.0, 0.0, 0.05]}})
    np.testing.assert_allclose(t.surface_pose[:3, 3], [0.0, 0.0, 0.07])
    np.testing.assert_allclose(t.com, [0.0, 0.0, 0.06])
    # closed form of a solid box: m (b^2 + c^2) / 12, ...
    np.testing.assert_allclose(np.diag(t.inertia), [1.2 * (0.04 + 0.0004) / 12, 1.2 * (0.09 + 0.0004) / 12, 1.2 * 0.13 / 12])
    np.testing.assert_allclose(box_inertia(1.2, [0.3, 0.2, 0.02]), t.inertia)
    legacy = parse_tray({}, {"xyz": [0.1, 0.0, 0.0], "rpy": [0.0, 0.0, 0.3]})
    new = parse_tray({"pose": {"xyz": [0.1, 0.0, 0.0], "rpy": [0.0, 0.0, 0.3]}})
    np.testing.assert_array_equal(legacy.surface_pose, new.surface_pose)
    # the paper scenario (tray in its robot file, no [tray] body) keeps the robot's own inertia
    s = _load(paper_dict)
    np.testing.assert_array_equal(np.asarray(s.robot.inertia), np.asarray(jw.load_robot("rx160", ee_link="tray").inertia))


@pytest.mark.parametrize(
    "tray, words",
    [
        ({"mass": 0.5}, ["tray.mass", "0.5", "size", "inertia"]),
        ({"size": [0.3, 0.2, 0.01]}, ["tray.size", "mass > 0"]),
        ({"mass": 0.5, "size": [0.3, 0.2, 0.01], "inertia": [0.1, 0.1, 0.1]}, ["tray.inertia", "not both"]),
        ({"mass": -1.0, "size": [0.3, 0.2, 0.01]}, ["tray.mass", "-1.0", ">= 0"]),
        ({"mass": 0.5, "size": [0.3, 0.0, 0.01]}, ["tray.size", "positive"]),
        ({"mass": 0.5, "inertia": [[1, 2, 0], [2, 1, 0], [0, 0, 1]]}, ["tray.inertia", "positive semidefinite"]),
        ({"mass": 0.5, "inertia": [1, 2]}, ["tray.inertia", "3x3"]),
        ({"pose": {"xyz": [0, 0]}}, ["tray.pose.xyz", "3 finite numbers"]),
        ({"pose": {"xyz": [0, 0, 0], "quat": [1, 0, 0, 0]}}, ["tray.pose", "rpy"]),
        ({"surface_height": "high"}, ["tray.surface_height", "high"]),
        ({"thickness": 0.01}, ["tray.thickness", "unknown key"]),
    ],
)
def test_bad_tray_table_names_field_value_and_what_is_valid(paper_dict, tray, words):
    d = copy.deepcopy(paper_dict)
    d["tray"] = {**d.get("tray", {}), **tray}
    if "pose" in tray:
        del d["robot"]["tray_offset"]
    msg = _err(d)
    for w in words:
        assert w in msg, (w, msg)


def test_tray_pose_and_robot_tray_offset_together_are_refused(paper_dict):
    d = copy.deepcopy(paper_dict)
    d["tray"]["pose"] = {"xyz": [0.0, 0.0, 0.01]}
    msg = _err(d)
    assert "robot.tray_offset" in msg and "tray.pose" in msg


# --- files: syntax and schema errors name the file and the place ---------------------------

def test_toml_syntax_error_is_reported_at_the_statement_that_is_wrong(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[robot]\nfile = "rx160"\n\n[ocp]\nN = [1, 2\n\n\n[goal]\nq = 1\n')  # unclosed array on line 5
    with pytest.raises(ScenarioError) as info:
        jw.load_scenario(str(p))
    msg = str(info.value)
    assert str(p) in msg and "line 5:" in msg and "Unclosed array" in msg and "\n" not in msg
    p.write_text('name = "x"\n# a comment\n\n[robot]\nfile = "rx160"\nee_link = \n[start]\n')
    msg = str(pytest.raises(ScenarioError, jw.load_scenario, str(p)).value)
    assert "line 6:" in msg and "Invalid value" in msg


def test_schema_error_names_the_file_and_the_field(tmp_path):
    p = tmp_path / "s.toml"
    text = open(builtin_scenario_path("paper")).read().replace("mass = 0.12", "mass = -0.12", 1)
    p.write_text(text)
    msg = str(pytest.raises(ScenarioError, jw.load_scenario, str(p)).value)
    assert msg.startswith(f"scenario file {p}: cups[0].mass = -0.12 is invalid")


def test_example_scenario_for_a_users_urdf_arm_loads_with_its_tray():
    """examples/ur_two_cups: the URDF ends at the flange, the tray comes from [tray]; its frame E
    is where the built-in UR5e (tray in the URDF) has it, and its inertia the same box's."""
    import os

    here = os.path.dirname(os.path.abspath(__file__))
    ex = jw.load_scenario(os.path.join(here, "..", "examples", "ur_two_cups", "scenario.toml"))
    ref = jw.load_scenario("ur5e")
    assert ex.robot.ee_link == "flange" and ex.robot.source.endswith(os.path.join("ur_two_cups", "my_arm.urdf"))
    assert ex.cup_names == ("left", "right")
    for q in (ex.q0, ex.qe):
        np.testing.assert_allclose(np.asarray(jw.tray_pose(ex.robot, q).pos), np.asarray(jw.tray_pose(ref.robot, q).pos), atol=1e-12)
    np.testing.assert_allclose(np.asarray(ex.robot.mass), np.asarray(ref.robot.mass), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(ex.robot.com), np.asarray(ref.robot.com), atol=1e-12)
    # the built-in URDF's tray inertia is rounded to 3 digits: the box gives it to 0.2 %
    np.testing.assert_allclose(np.asarray(ex.robot.inertia), np.asarray(ref.robot.inertia), atol=1e-5)
