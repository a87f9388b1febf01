"""Clearance of the robot, the tray and the cups from the scenario's obstacles.

The bodies are capsules fitted to the kinematic model (the robot files' collision meshes are not
read):

* link j: the segment from joint j's axis point (``joint_anchor``) to joint j+1's, the last link's
  to the EE flange, radius ``[clearance] link_radius``;
* the tray: ``TRAY_CAPSULES`` capsules side by side along the long side of the usable surface
  ``[tray] extent`` in frame E, that together cover it (radius: half a capsule's share of the short
  side);
* cup i: the segment along the tray normal from its footprint centre to twice its centre of mass
  height, radius its footprint radius (it covers an upright cylinder of that height).

A clearance row per (body, obstacle) pair, normalised as every node row (<= 0 holds):
(margin - distance) / ``CLEARANCE_SCALE``, at every node and half an interval before and after it
(``HALF_STEPS``)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .distance import capsule_box_distance, capsule_capsule_distance
from .kinematics import _tray_in_last_link, link_poses

CLEARANCE_SCALE = 0.1
"""[m] distance that counts 1 in a normalised clearance row."""

TRAY_CAPSULES = 2
"""Capsules side by side that cover the tray's usable surface."""


def body_names(scenario) -> list[str]:
    """Name of every body capsule, in row order: links, tray parts, cups."""
    return list(scenario.robot.link_names) + [f"tray{i + 1}" for i in range(TRAY_CAPSULES)] + list(scenario.cup_names)


def body_capsules(scenario, q):
    """(a [B, 3], b [B, 3], radius [B]): the body capsules (module doc) at joint values q [n], world frame."""
    robot, obs = scenario.robot, scenario.obstacles
    poses = link_poses(robot, q)
    axis_pts = poses.pos + jnp.einsum("nij,nj->ni", poses.rot, robot.joint_anchor)
    flange = poses.pos[-1] + poses.rot[-1] @ robot.ee_pos
    a_link, b_link = axis_pts, jnp.concatenate([axis_pts[1:], flange[None]], axis=0)
    r_loc, p_loc = _tray_in_last_link(robot)
    rot_e, pos_e = poses.rot[-1] @ r_loc, poses.pos[-1] + poses.rot[-1] @ p_loc
    x0, x1, y0, y1 = (scenario.tray_extent[i] for i in range(4))
    along_x = (x1 - x0) >= (y1 - y0)
    # in (long, short) coordinates, then mapped to (x, y) of frame E
    lo_l, hi_l = jnp.where(along_x, x0, y0), jnp.where(along_x, x1, y1)
    lo_s, hi_s = jnp.where(along_x, y0, x0), jnp.where(along_x, y1, x1)
    share = (hi_s - lo_s) / TRAY_CAPSULES
    mids = lo_s + share * (jnp.arange(TRAY_CAPSULES) + 0.5)
    zero = jnp.zeros_like(mids)

    def in_e(long, short, z):
        x, y = jnp.where(along_x, long, short), jnp.where(along_x, short, long)
        return jnp.stack([x, y, z], axis=-1)

    ta, tb = in_e(lo_l + zero, mids, zero), in_e(hi_l + zero, mids, zero)
    r_tray = jnp.broadcast_to(share / 2.0, (TRAY_CAPSULES,))
    parts_a, parts_b, radii = [a_link, pos_e[None, :] + ta @ rot_e.T], [b_link, pos_e[None, :] + tb @ rot_e.T], [obs.link_radius, r_tray]
    if scenario.n_cups:
        cups = scenario.cups
        foot = jnp.concatenate([cups.position, jnp.zeros_like(cups.com_height)[:, None]], axis=1)
        top = jnp.concatenate([cups.position, 2.0 * cups.com_height[:, None]], axis=1)
        parts_a.append(pos_e[None, :] + foot @ rot_e.T)
        parts_b.append(pos_e[None, :] + top @ rot_e.T)
        radii.append(cups.footprint_radius)
    return jnp.concatenate(parts_a), jnp.concatenate(parts_b), jnp.concatenate(radii)


def body_obstacle_distances(scenario, q):
    """[B, O] signed distance (m) of every body capsule to every obstacle (capsules, then boxes)."""
    obs = scenario.obstacles
    a, b, r = body_capsules(scenario, q)

    def one_body(ai, bi, ri):
        d_cap = jax.vmap(lambda oa, ob, orr: capsule_capsule_distance(ai, bi, ri, oa, ob, orr))(obs.cap_a, obs.cap_b, obs.cap_radius)
        d_box = jax.vmap(lambda c, rot, h: capsule_box_distance(ai, bi, ri, c, rot, h))(obs.box_center, obs.box_rot, obs.box_half)
        return jnp.concatenate([d_cap, d_box])

    return jax.vmap(one_body)(a, b, r)


HALF_STEPS = ("", "@-h/2", "@+h/2")
"""Where a node's clearance rows look: at the node, and half an interval h = t_e / N before and
after it on the node's own quadratic motion q +- qd h/2 + qdd h^2/8 (the rows of the next and
previous interval's midpoints, whose cubic term u h^3/48 is left out), so that a thin obstacle
cannot pass between two nodes."""


def clearance_rows(scenario, q):
    """[B * O] normalised clearance rows (margin - distance) / ``CLEARANCE_SCALE`` at joint values
    q [n], body-major."""
    d = body_obstacle_distances(scenario, q)
    return ((scenario.obstacles.margin - d) / CLEARANCE_SCALE).reshape(-1)


def node_clearance_rows(scenario, q, qd, qdd, t_e):
    """[3 B O] the clearance rows of a node (joint values, speeds, accelerations, final time t_e) at
    the ``HALF_STEPS``."""
    h = t_e / scenario.N
    qs = [q, q - 0.5 * h * qd + 0.125 * h * h * qdd, q + 0.5 * h * qd + 0.125 * h * h * qdd]
    return jnp.concatenate([clearance_rows(scenario, x) for x in qs])


def clearance_names(scenario) -> list[str]:
    """Names ``clearance:BODY/OBSTACLE[@-h/2 | @+h/2]`` of the node clearance rows."""
    return [f"clearance:{b}/{o}{w}" for w in HALF_STEPS for b in body_names(scenario) for o in scenario.obstacles.names]
