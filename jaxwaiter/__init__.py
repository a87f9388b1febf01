"""jaxwaiter: differentiable time-optimal motion of a robot carrying loose cups on a tray.

Importing switches JAX to float64 (see ``jaxwaiter._config``); nothing is computed or compiled.
"""

from ._config import enable_x64 as _enable_x64
from ._version import __version__  # noqa: F401

_enable_x64()

from .dynamics.contact import ContactMargins, contact_margins, contact_wrenches_tray  # noqa: E402
from .dynamics.inverse_dynamics import (  # noqa: E402
    inverse_dynamics,
    inverse_dynamics_with_objects,
    joint_friction,
)
from .dynamics.kinematics import (  # noqa: E402
    ee_pose,
    link_poses,
    tray_jacobian,
    tray_motion,
    tray_point_motion,
    tray_pose,
)
from ._xla import compiler_options, jit  # noqa: E402
from .errors import JaxwaiterError, ModelError, ScenarioError  # noqa: E402
from .model.cup import Cup, make_cup, stack_cups  # noqa: E402
from .model.loader import load_robot  # noqa: E402
from .model.robot import Robot  # noqa: E402
from .scenario.scenario import Scenario, load_scenario  # noqa: E402
from .solver.options import SolverOptions  # noqa: E402
from .solver.solution import Solution  # noqa: E402
from .solver.solve import solve  # noqa: E402
from .solver.status import Status  # noqa: E402
from .solver.functional import solve_jax  # noqa: E402
from .studies.design import LayoutOptions, design_layout  # noqa: E402
from .studies.params import with_params  # noqa: E402
from .studies.sweep import sweep  # noqa: E402
from .verification.api import Verification, verify  # noqa: E402  (physics verification in MuJoCo)


__all__ = [
    "ContactMargins",
    "Cup",
    "JaxwaiterError",
    "ModelError",
    "Robot",
    "Scenario",
    "Solution",
    "SolverOptions",
    "Status",
    "ScenarioError",
    "compiler_options",
    "contact_margins",
    "contact_wrenches_tray",
    "ee_pose",
    "inverse_dynamics",
    "inverse_dynamics_with_objects",
    "jit",
    "joint_friction",
    "link_poses",
    "load_robot",
    "load_scenario",
    "solve",
    "solve_jax",
    "sweep",
    "design_layout",
    "LayoutOptions",
    "with_params",
    "make_cup",
    "stack_cups",
    "tray_jacobian",
    "tray_motion",
    "tray_point_motion",
    "tray_pose",
    "Verification",
    "verify",
]
