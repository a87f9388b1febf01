"""Feasibility of the default start: the constraints of the path held at rest, the start margins
they allow, and the certificate of infeasibility.

The default initial guess runs one normalised path q0 -> qe in a final time t_e; as t_e grows,
its node constraints tend to their values at rest along the path (gravity, the cups' weight:
no speed, no acceleration). The interior point needs a strictly interior start, and a margin
keeps it away from the boundary; but a fixed margin fails where a constraint's slack at rest
is smaller than the margin (low friction: the slip and twist rows at rest are about -mu0 and
-2/3 mu0; a torque limit just above the static load), although the problem is feasible.

The start margin of every (node, row) is therefore ``min(init_margin, init_margin_fraction *
slack at rest)``: a slow enough run of the path meets it whenever the path at rest is strictly
feasible. The nodes 0 and N are the start and the goal, fixed at rest: no trajectory changes
their rows, so a row that is > 0 there certifies that the problem is infeasible (its value is
the least possible largest violation), with that row named. A row that is >= 0 at rest only
inside the path (not at the ends) blocks this start only, not the problem."""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp

from ..problem import POSITION_GROUPS, TimeScaling, constraint_layout, time_scaled_node_constraints
from ..scenario.scenario import Scenario
from .status import Status

REST_TIME = 1e6
"""Final time (s) at which the path counts as held at rest (speeds ~1e-6 of their t_e = 1 values)."""


class RestVerdict(NamedTuple):
    """What the path held at rest says of the problem (scalars: small enough to carry per lane)."""

    certificate: Any
    """[] the largest row at the start and goal nodes (fixed at rest): > 0 proves infeasibility."""
    certificate_node: Any
    """[] int: 0 (start) or N (goal), the node of ``certificate``."""
    certificate_row: Any
    """[] int: the node-constraint row of ``certificate``."""
    worst_rest: Any
    """[] the largest row of the path at rest over all nodes."""
    worst_rest_node: Any
    """[] int: its node."""
    worst_rest_row: Any
    """[] int: its row."""


class RestFeasibility(NamedTuple):
    """The constraints of the path held at rest and what follows from them."""

    rest: Any
    """[N+1, m] node constraints of the path at rest."""
    margin: Any
    """[N+1, m] start margin per node and row (0 for the joint-position rows)."""
    path_ok: Any
    """[] bool: every row of the path at rest is < 0 (a slow enough run is strictly feasible)."""
    verdict: RestVerdict
    """The certificate of infeasibility and the worst row at rest."""


class StartCheck(NamedTuple):
    """Whether the default initial guess found a start, and why not (scalars, ``start_failure``)."""

    feasible: Any
    """[] bool: a final time was found at which every constraint holds with its start margin."""
    max_constraint: Any
    """[] the guess's largest normalised constraint."""
    worst_row: Any
    """[] int: its node-constraint row (-1: a jerk row)."""
    verdict: RestVerdict
    """The path at rest: the certificate of infeasibility and the worst row (``RestFeasibility``)."""

    def no_start_status(self):
        """[] int32: the status of a solve without a start: INFEASIBLE with the certificate,
        else MAX_ITERATIONS (no start along the default path is no proof of infeasibility)."""
        return jnp.where(self.verdict.certificate > 0.0, int(Status.INFEASIBLE), int(Status.MAX_ITERATIONS)).astype(jnp.int32)


def rest_feasibility(scenario: Scenario, ts: TimeScaling, margin, fraction) -> RestFeasibility:
    """``RestFeasibility`` of the path of ``ts`` with the start margin ``margin`` and the fraction
    ``fraction`` of the slack at rest that a margin may take (module doc)."""
    rest = time_scaled_node_constraints(scenario, ts, jnp.asarray(REST_TIME, ts.s1.dtype))
    n_nodes, m = rest.shape
    position = constraint_layout(scenario).mask(*POSITION_GROUPS)[None, :]
    slack = jnp.maximum(-rest, 0.0)
    marg = jnp.where(position, 0.0, jnp.minimum(margin, fraction * slack))
    ends = jnp.stack([rest[0], rest[-1]])
    k_end = jnp.argmax(jnp.max(ends, axis=1))
    row_end = jnp.argmax(ends[k_end])
    flat = jnp.argmax(rest)
    return RestFeasibility(
        rest=rest,
        margin=marg,
        path_ok=jnp.all(rest < 0.0),
        verdict=RestVerdict(
            certificate=ends[k_end, row_end],
            certificate_node=jnp.where(k_end == 0, 0, n_nodes - 1),
            certificate_row=row_end,
            worst_rest=rest.reshape(-1)[flat],
            worst_rest_node=flat // m,
            worst_rest_row=flat % m,
        ),
    )


__all__ = ["REST_TIME", "RestFeasibility", "RestVerdict", "StartCheck", "rest_feasibility"]
