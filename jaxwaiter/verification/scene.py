"""The MuJoCo scene of a scenario: for every cup a free cup body on its own tray patch.

Tray. The tray is replayed kinematically (replay.py): its pose along the trajectory is
jaxwaiter's forward kinematics of q(t), and every cup stands on its own *tray patch*, a heavy
free body (``patch_mass``, isotropic inertia) that carries a collision box the size of the
tray (``tray_extent``, in frame E) and whose origin sits at that cup's centre of mass at rest.
The patches are driven by feed-forward wrenches (``xfrc_applied``) that reproduce the tray's
pose exactly at every time step (discrete-consistent with MuJoCo's semi-implicit Euler).
Why not the robot arm itself: MuJoCo's contact constraint leaves out the J'(q) qd term of the
constraint acceleration and relies on velocity stabilisation (-b v) to absorb it. On a tray
carried by revolute joints that term is the centripetal acceleration of the contact point
(about 13 m/s^2 for the paper's base rotation at 1.5 m reach), which the stabilisation turns
into a steady spurious slip velocity of J'qd / b: measured 9 mm of slip at mu = 0.7 where the
model needs 0.5, halving when b doubles. A free patch whose origin is the cup's centre of mass
has, while the cup sticks, the same J'qd at the contact as the cup: the term cancels.

Contact representation (the same in C MuJoCo and MJX 3.17, which has no cylinder-box pair):
each cup's footprint is ``2 * n_ring`` small spheres (radius ``sphere_radius``) on two aligned
rings, the first sphere of each on the tray's +x axis:

- the *load ring*: ``n_ring`` spheres at radius (2/3) r0 whose lowest points lie in the
  footprint plane; they carry the cup at rest and while it slides or twists;
- the *rim*: ``n_ring`` spheres at radius r0, raised by ``rim_gap`` (3 um, about twice the rest
  penetration): they touch as soon as the cup rocks towards its edge, so the support polygon is
  the regular n_ring-gon inscribed in the footprint circle and the cup tips about the rim at r0
  (exactly r0 towards a sphere, at least r0 cos(pi / n_ring) = 0.924 r0 between two).

Every sphere has sliding friction mu (condim 3, elliptic cone); the tray box has friction 0
(MuJoCo takes the larger coefficient of the two geoms, so each cup's mu rules). Hence

- sliding starts at |f_t| = mu f_z (the sum of the sphere cones under a common slip direction);
- twisting about the footprint centre starts at |M_z| = mu f_z (2/3) r0, the torsional limit of
  a uniformly loaded disc (docs/formulation.md, cup conditions), because the load ring, all at one radius,
  carries f_z. That is the calibration; no condim-4 torsional friction is used (it would add to
  the rings' friction). Why not one flat layout (rim plus an inner ring at r0 / 3, mean radius
  (2/3) r0): measured, once the spheres slide MuJoCo's elliptic soft cone shifts normal load to
  the faster-sliding rim (0.103 N against 0.044 N per sphere under a twisting torque, 0.074 N
  each at rest), and that footprint held 1.25 to 1.5 times the twisting limit.
  Why not a larger gap: at 10 um the tall cup fell at 95 % of its tipping acceleration (the rim
  impact after rocking across the gap), at 3 um it stands up to the model's limit.

Contact parameters (``ContactParams``): solref (0.005, 1), a time constant of 5 steps,
critically damped (cups sink about 10 um; stable with the 1 ms Euler step); solimp
(0.95, 0.99, 0.001); cone elliptic (the pyramidal cone inscribes the friction circle and slips
at mu / sqrt(2) diagonally); impratio 10 (friction rows 10x stiffer than the normal rows, so
static friction holds with negligible creep). Solver: Newton, 30 iterations, tolerance 1e-10.

Bodies: cup i's body has its origin at the centre of mass, axes parallel to frame E, the
scenario's mass and inertia (about the COM); its spheres sit at (x, y, rho - h_c). Collision
bits keep cup i on patch i only (so at most 30 cups).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..errors import field_error


@dataclasses.dataclass(frozen=True)
class ContactParams:
    """Simulation and contact parameters of the verification scene (every field has a default)."""

    timestep: float = 0.001
    """Integration step (s)."""
    n_ring: int = 8
    """Spheres per footprint ring (rim at r0, raised by rim_gap, and load ring at (2/3) r0)."""
    rim_gap: float = 3.0e-6
    """Height (m) of the rim spheres above the footprint plane: they touch only when the cup
    rocks towards its rim (tipping), so at rest and in sliding the load ring carries f_z."""
    sphere_radius: float = 0.0005
    """Radius of the footprint spheres (m); their lowest points lie in the footprint plane."""
    solref: tuple = (0.005, 1.0)
    """MuJoCo solref (time constant s, damping ratio) of the cup-tray contacts."""
    solimp: tuple = (0.95, 0.99, 0.001, 0.5, 2.0)
    """MuJoCo solimp of the cup-tray contacts."""
    impratio: float = 10.0
    """Ratio of frictional to normal constraint impedance (elliptic cones)."""
    cone: str = "elliptic"
    """Friction cone ('elliptic' or 'pyramidal')."""
    iterations: int = 30
    """Constraint solver (Newton) iterations."""
    ls_iterations: int = 20
    """Line-search iterations of the constraint solver."""
    tolerance: float = 1e-10
    """Constraint solver tolerance."""
    patch_mass: float = 10.0
    """Mass of each tray patch (kg). Heavier is not better: at 1e4 kg the Newton solver's
    relative tolerance stops on the patch's scale and returns cup contact forces that are off
    by 200 % (measured); at 10 kg the forces match the model to 0.1 % of m g."""
    patch_inertia: float = 0.1
    """Isotropic rotational inertia of each tray patch (kg m^2): no gyroscopic torque."""
    tray_thickness: float = 0.01
    """Thickness of the collision box under the tray surface (m)."""
    tray_half_extent_cap: float = 0.5
    """Half size (m) of the tray box along an axis where the scenario's tray extent is unbounded."""


@dataclasses.dataclass(frozen=True)
class Scene:
    """A compiled verification scene and the indices the replay and the metrics need."""

    model: Any
    """mujoco.MjModel of the scene (base case: the scenario's mu0 and masses)."""
    params: ContactParams
    """The parameters it was built with."""
    cup_qpos: np.ndarray
    """[k] first qpos index of each cup's free joint (pos 3, quat 4)."""
    cup_dof: np.ndarray
    """[k] first dof index of each cup's free joint."""
    cup_body: np.ndarray
    """[k] body id of each cup."""
    cup_geoms: np.ndarray
    """[k, 2 n_ring] geom ids of each cup's footprint spheres."""
    patch_qpos: np.ndarray
    """[k] first qpos index of each tray patch's free joint."""
    patch_dof: np.ndarray
    """[k] first dof index of each tray patch's free joint."""
    patch_body: np.ndarray
    """[k] body id of each tray patch."""
    patch_geom: np.ndarray
    """[k] geom id of each tray patch's box."""


def footprint_layout(n_ring: int) -> np.ndarray:
    """[2 n_ring, 2] sphere positions in units of r0: the rim ring, then the load ring at (2/3) r0,
    aligned, the first sphere of each ring on the +x axis of the tray frame."""
    ang = 2.0 * np.pi * np.arange(n_ring) / n_ring
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    return np.concatenate([ring, ring * (2.0 / 3.0)])


def _tray_box(extent: np.ndarray, params: ContactParams) -> tuple[np.ndarray, np.ndarray]:
    """(centre [3], half sizes [3]) of the tray box in frame E."""
    cap = params.tray_half_extent_cap
    lo = np.where(np.abs(extent[[0, 2]]) < 1e6, extent[[0, 2]], -cap)
    hi = np.where(np.abs(extent[[1, 3]]) < 1e6, extent[[1, 3]], cap)
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, -params.tray_thickness / 2])
    half = np.array([(hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2, params.tray_thickness / 2])
    return centre, half


def build_scene(scenario, params: ContactParams | None = None) -> Scene:
    """Compile the verification scene of ``scenario`` (see the module doc). Bodies are placed
    at the origin; ``replay.initial_qpos`` puts them on the tray at q0."""
    import mujoco

    params = params or ContactParams()
    if params.cone not in ("elliptic", "pyramidal"):
        raise field_error("ContactParams.cone", params.cone, "'elliptic' or 'pyramidal'")
    if params.n_ring < 3:
        raise field_error("ContactParams.n_ring", params.n_ring, "an integer >= 3")
    k = scenario.n_cups
    if k == 0:
        raise field_error("scenario.cups", [], "at least one cup to verify")
    if k > 30:
        raise field_error("scenario.cups", f"{k} cups", "at most 30 cups (one collision bit per cup)")
    spec = mujoco.MjSpec()
    spec.modelname = f"verify_{scenario.name}"
    spec.option.timestep = params.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC if params.cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
    spec.option.impratio = params.impratio
    spec.option.iterations = params.iterations
    spec.option.ls_iterations = params.ls_iterations
    spec.option.tolerance = params.tolerance
    spec.option.gravity = np.asarray(scenario.robot.gravity, dtype=float)

    box_c, box_h = _tray_box(np.asarray(scenario.tray_extent, dtype=float), params)
    layout = footprint_layout(params.n_ring)
    cups = scenario.cups
    rho = params.sphere_radius
    for i, cname in enumerate(scenario.cup_names):
        r0, h_c = float(cups.footprint_radius[i]), float(cups.com_height[i])
        if rho >= h_c:
            raise field_error(f"cups[{i}].com_height", h_c, f"above the footprint spheres' radius {rho} m")
        com = np.concatenate([np.asarray(cups.position[i], dtype=float), [h_c]])
        patch = spec.worldbody.add_body(name=f"verify_patch_{cname}")
        patch.add_freejoint(name=f"verify_patch_{cname}_free")
        patch.ipos = np.zeros(3)
        patch.iquat = np.array([1.0, 0.0, 0.0, 0.0])
        patch.mass = params.patch_mass
        patch.inertia = np.full(3, params.patch_inertia)
        patch.explicitinertial = True
        patch.add_geom(
            name=f"verify_patch_{cname}_box", type=mujoco.mjtGeom.mjGEOM_BOX, size=box_h, pos=box_c - com,
            contype=1 << i, conaffinity=0, condim=3, friction=np.zeros(3), solref=np.asarray(params.solref),
            solimp=np.asarray(params.solimp), mass=0.0, rgba=np.array([0.7, 0.7, 0.75, 0.3]),
        )
        body = spec.worldbody.add_body(name=f"verify_cup_{cname}")
        body.add_freejoint(name=f"verify_cup_{cname}_free")
        body.ipos = np.zeros(3)
        body.iquat = np.array([1.0, 0.0, 0.0, 0.0])
        body.mass = float(cups.mass[i])
        body.fullinertia = np.asarray(cups.inertia[i], dtype=float)[[0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]]
        body.explicitinertial = True
        for s, (x, y) in enumerate(layout):
            lift = params.rim_gap if s < params.n_ring else 0.0
            body.add_geom(
                name=f"verify_cup_{cname}_s{s}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=np.array([rho, 0.0, 0.0]),
                pos=np.array([x * r0, y * r0, rho - h_c + lift]), contype=0, conaffinity=1 << i, condim=3,
                friction=np.array([float(cups.mu0[i]), 0.0, 0.0]), solref=np.asarray(params.solref),
                solimp=np.asarray(params.solimp), mass=0.0, rgba=np.array([0.2, 0.4, 0.9, 1.0]),
            )
    model = spec.compile()

    def ids(fmt, kind):
        return np.array([getattr(model, kind)(fmt.format(c)).id for c in scenario.cup_names])

    cj, pj = ids("verify_cup_{}_free", "joint"), ids("verify_patch_{}_free", "joint")
    cg = np.array([[model.geom(f"verify_cup_{c}_s{s}").id for s in range(len(layout))] for c in scenario.cup_names])
    return Scene(
        model=model, params=params,
        cup_qpos=model.jnt_qposadr[cj].copy(), cup_dof=model.jnt_dofadr[cj].copy(), cup_body=ids("verify_cup_{}", "body"),
        cup_geoms=cg, patch_qpos=model.jnt_qposadr[pj].copy(), patch_dof=model.jnt_dofadr[pj].copy(),
        patch_body=ids("verify_patch_{}", "body"), patch_geom=ids("verify_patch_{}_box", "geom"),
    )
