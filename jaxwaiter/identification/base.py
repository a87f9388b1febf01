"""Base parameters: the identifiable linear combinations of the standard parameters.

Notation: P standard parameters, r base parameters, rows = S n of a stacked regressor.

The stacked regressor W [S n, P] at random states is decomposed by QR with column pivoting,
W E = Q R. Its numerical rank r is the number of |R_kk| above

    tol = max(max(S n, P) * eps_float64, RANK_RTOL) * |R_00|          (``rank_tolerance``)

The first term is the usual LAPACK-style round-off criterion; the second (1e-6) drops
combinations whose torques are a millionth of the largest column's: no measurement resolves
them. They arise from angles rounded in robot files (a URDF's rpy = 1.570796327 leaves two
joint axes 2e-10 rad off perpendicular, and a link's inertia about its own axis then reaches
the previous joint with that factor); kept, they are estimated as +-1e8 pairs that cancel.
The gap between kept and dropped |R_kk| is printed by ``BaseParameters.gap``. The first r pivoted columns (``independent``) are
kept; each remaining column is the combination W_dep = W_ind beta, beta = R_11^-1 R_12, so

    W p = W_b p_b,   W_b = W[:, independent],   p_b = K p,   K[:, independent] = I, K[:, dependent] = beta.

Entries of beta below ``round_tol`` (relative to the largest, default ``RANK_RTOL``) are set
to zero; they are round-off of structural zeros (or of the rounded angles above).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from .._pytree import pytree_dataclass, static_field
from ..model.robot import Robot
from .regressor import parameter_names, random_states, stacked_regressor


@pytree_dataclass
class BaseParameters:
    """Map from the P standard parameters to the r base parameters (numpy, not traced)."""

    K: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[r, P] base map: p_b = K p."""
    independent: tuple = static_field(default=())
    """Indices (into p) of the r standard parameters that lead each base combination."""
    dependent: tuple = static_field(default=())
    """Indices of the P - r columns that are combinations of the independent ones (or zero)."""
    names: tuple = static_field(default=())
    """Name of each base parameter: its combination, e.g. 'izz_link_1 + 1.2*m_link_2 + ia_joint_1'."""
    diag_r: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[P] |R_kk| of the pivoted QR, in pivot order."""
    tolerance: float = static_field(default=0.0)
    """Rank tolerance used on |R_kk|."""

    @property
    def n_base(self) -> int:
        """Number of base parameters r."""
        return len(self.independent)

    @property
    def gap(self) -> float:
        """|R_(r-1)(r-1)| / |R_rr|: how far the rank decision is from the tolerance."""
        d = self.diag_r
        if self.n_base >= len(d):
            return np.inf
        return float(d[self.n_base - 1] / max(d[self.n_base], 1e-300))

    def base_values(self, p) -> np.ndarray:
        """p_b = K p [r] of a standard parameter vector p [P]."""
        return self.K @ np.asarray(p, float)

    def base_regressor(self, W) -> np.ndarray:
        """W_b [..., r] (the independent columns) of a regressor W [..., P]."""
        return np.asarray(W)[..., list(self.independent)]


RANK_RTOL = 1e-6
"""Smallest |R_kk| / |R_00| counted as an identifiable direction (see the module docstring)."""


def rank_tolerance(rows: int, cols: int, r00: float, rtol: float = RANK_RTOL) -> float:
    """The rank tolerance max(max(rows, cols) * eps, rtol) * |R_00| of a pivoted QR."""
    return max(max(rows, cols) * np.finfo(float).eps, rtol) * abs(r00)


def _combination_name(lead: str, terms: list[tuple[float, str]]) -> str:
    out = lead
    for c, nm in terms:
        sign = "-" if c < 0 else "+"
        mag = abs(c)
        coef = "" if abs(mag - 1.0) < 1e-9 else f"{mag:.6g}*"
        out += f" {sign} {coef}{nm}"
    return out


def base_from_regressor(W, names, round_tol: float = 1e-6) -> BaseParameters:
    """Base parameters from a stacked regressor W [rows, P] (or [S, n, P]) and the P names."""
    W = np.asarray(W, float)
    W = W.reshape(-1, W.shape[-1])
    rows, P = W.shape
    _, R, piv = scipy.linalg.qr(W, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    d = np.concatenate([d, np.zeros(P - d.size)])
    tol = rank_tolerance(rows, P, d[0])
    r = int(np.sum(d > tol))
    ind, dep = piv[:r], piv[r:]
    beta = scipy.linalg.solve_triangular(R[:r, :r], R[:r, r:P]) if dep.size else np.zeros((r, 0))
    if beta.size:
        beta[np.abs(beta) < round_tol * max(1.0, np.max(np.abs(beta)))] = 0.0
    K = np.zeros((r, P))
    K[np.arange(r), ind] = 1.0
    K[:, dep] = beta
    # list the base parameters in standard order of their leading parameter
    order = np.argsort(ind)
    ind, K = ind[order], K[order]
    base_names = tuple(
        _combination_name(names[i], [(K[k, j], names[j]) for j in dep if K[k, j] != 0.0]) for k, i in enumerate(ind)
    )
    return BaseParameters(
        K=K, independent=tuple(int(i) for i in ind), dependent=tuple(int(j) for j in sorted(dep)),
        names=base_names, diag_r=d, tolerance=float(tol),
    )


def base_parameters(robot: Robot, n_states: int = 200, seed: int = 0) -> BaseParameters:
    """Base parameters of ``robot`` from its regressor at ``n_states`` random states inside
    the joint limits (``regressor.random_states``)."""
    q, qd, qdd = random_states(robot, n_states, seed)
    W = stacked_regressor(robot, q, qd, qdd)
    return base_from_regressor(W, parameter_names(robot))
