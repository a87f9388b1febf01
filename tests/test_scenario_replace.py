"""Scenario.replace: changed fields, the same program structure for changed numbers, clear errors."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxwaiter as jw
from jaxwaiter.errors import ScenarioError


@pytest.fixture(scope="module")
def paper():
    return jw.load_scenario("paper")


def _signature(scen):
    """What a compiled program is keyed on: the tree structure and each leaf's shape and dtype."""
    leaves, tree = jax.tree_util.tree_flatten(scen)
    return tree, [(np.shape(x), jnp.asarray(x).dtype, getattr(x, "weak_type", False)) for x in leaves]


def test_replace_changes_only_the_named_fields(paper):
    new = paper.replace(N=60, path_following=True)
    assert (new.N, new.path_following) == (60, True)
    assert (paper.N, paper.path_following) == (150, False)  # the original is untouched
    np.testing.assert_array_equal(new.q0, paper.q0)
    assert new.robot is paper.robot and new.cups is paper.cups


def test_a_changed_number_keeps_the_program_structure(paper):
    # python floats and lists become float64 arrays like the loaded ones: no recompile
    new = paper.replace(slip_twist_coupling=1, k=0.5, q0=list(np.asarray(paper.q0) + 0.01), tray_extent=(-0.2, 0.2, -0.2, 0.2))
    assert _signature(new) == _signature(paper)
    assert float(new.slip_twist_coupling) == 1.0 and float(new.k) == 0.5
    # a structural change is a different program
    assert _signature(paper.replace(N=60)) != _signature(paper)


def test_replace_under_jit_passes_tracers_through(paper):
    f = jax.jit(lambda c: paper.replace(slip_twist_coupling=c).slip_twist_coupling * 2.0)
    assert float(f(0.25)) == 0.5


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"N": 1}, "N = 1 is invalid: an integer >= 2"),
        ({"N": 30.0}, "N = 30.0 is invalid: an integer >= 2"),
        ({"N": True}, "N = True is invalid"),
        ({"path_following": "yes"}, "path_following = 'yes' is invalid: True or False"),
        ({"slip_twist_coupling": 1.5}, r"slip_twist_coupling = 1.5 is invalid: a number in \[0, 1\]"),
        ({"k": -1.0}, "k = -1.0 is invalid: a number >= 0"),
        ({"q0": [0.0, 1.0]}, r"q0 = \[0.0, 1.0\] is invalid: an array of shape \(6,\)"),
        ({"qe": [0.0, 0.0, 0.0, 0.0, 0.0, float("nan")]}, "qe = .* is invalid: finite numbers"),
        ({"tray_extent": (0.2, -0.2, -0.2, 0.2)}, "tray_extent = .* is invalid: .*x_min < x_max"),
        ({"cup_names": ("only_one",)}, "cup_names = .* is invalid: one name per cup: 2 cups"),
        ({"robot": "rx160"}, "robot = 'str' is invalid: a jaxwaiter Robot"),
        ({"mu0": 0.6}, r"Scenario.replace\(mu0=...\) = 0.6 is invalid: an unknown field; valid fields: \['robot'"),
    ],
)
def test_bad_changes_name_the_field_and_what_is_valid(paper, changes, message):
    with pytest.raises(ScenarioError, match=message):
        paper.replace(**changes)


def test_a_robot_with_other_joints_needs_matching_poses(paper):
    panda = jw.load_scenario("panda")  # 7 joints, the paper robot 6
    with pytest.raises(ScenarioError, match=r"q0 = \(6,\) is invalid: shape \(7,\)"):
        paper.replace(robot=panda.robot)
    moved = paper.replace(robot=panda.robot, q0=panda.q0, qe=panda.qe)
    assert moved.robot.n_joints == 7 and np.shape(moved.q0) == (7,)
