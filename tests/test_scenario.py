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
