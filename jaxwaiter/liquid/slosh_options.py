"""Options of the slosh-aware problem: the band of first-mode frequencies its rows must hold
for, the rim gain, the damping, with defaults from the SPH calibration of the paper's cup.

The SPH of the paper's cup (3-D, dx = 3 mm, six motions, fillings 20-60 mm; docs/benchmarks.md,
"Sloshing model against the SPH") puts its first mode 4-9 % below the linear theory's
(fitted omega / theory 0.906-0.959) and, fitted on the whole wall-height series, a rim gain of
1.00-1.25 x theory (``CALIBRATION``). A motion timed against one frequency can meet the
liquid's true frequency out of phase, so by default the rows hold for three models at
0.90, 0.95 and 1.0 x the theory's frequency (``omega_scales``), with the rim gain raised to
the calibrated one where that is above theory (``gain_scale`` None). The damping stays the
theory's (water's viscous boundary layer, zeta ~ 0.006): the SPH's 0.14-0.25 comes from its
artificial viscosity, and less damping is the conservative side for the surface and the
oscillation left after the stop.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import field_error

CALIBRATION = ((0.020, 0.959, 1.255), (0.030, 0.918, 0.998), (0.040, 0.929, 1.248), (0.050, 0.918, 1.159),
               (0.060, 0.906, 1.197))
"""(filling height (m), first-mode frequency / theory, rim gain / theory) of the paper's cup,
fitted to the SPH (3-D, dx = 3 mm, six motions; ``slosh_calibration_h200_2026-12-17.json``)."""


def calibrated_gain_scale(fill: float) -> float:
    """The SPH-fitted rim gain / theory at ``fill`` (m), linear between the calibrated fillings
    and constant beyond them, never below 1 (theory's)."""
    h, _, g = np.asarray(CALIBRATION).T
    return max(1.0, float(np.interp(float(fill), h, g)))


@dataclasses.dataclass(frozen=True)
class SloshOptions:
    """How the slosh-aware problem models the liquid (every number in SI units)."""

    omega_scales: tuple = (0.90, 0.95, 1.0)
    """First-mode frequencies, times the linear theory's, of the models whose surface, residual
    and contact rows must all hold (one model per entry, each its own slosh states)."""
    gain_scale: float | None = None
    """Rim gain (free-surface rise at the wall per metre of slosh displacement), times the
    theory's; None: the SPH-calibrated gain at the filling where above 1 (``calibrated_gain_scale``)."""
    zeta: float | None = None
    """Damping ratio of every model; None: the theory's (viscous boundary layer)."""
    max_iterations: int = 300
    """Interior-point iteration cap of the slosh-aware solve (``SolverOptions.ip.max_iterations``
    is replaced by it): from the default initial guess the paper scenario needs 35-60."""
    mu_init: float = 1e-4
    """First barrier parameter of the slosh-aware solve (``SolverOptions.ip.mu_init`` is
    replaced by it; the solve starts from the default initial guess)."""

    def __post_init__(self):
        sc = tuple(self.omega_scales) if isinstance(self.omega_scales, (tuple, list)) else None
        if not sc or not all(isinstance(w, (int, float)) and 0.5 <= float(w) <= 1.5 for w in sc) or len(set(sc)) != len(sc):
            raise field_error("SloshOptions.omega_scales", self.omega_scales,
                              "a non-empty tuple of distinct numbers in [0.5, 1.5] (frequency / theory)", ValueError)
        object.__setattr__(self, "omega_scales", tuple(float(w) for w in sc))
        if self.gain_scale is not None and not (isinstance(self.gain_scale, (int, float)) and 0.5 <= self.gain_scale <= 3.0):
            raise field_error("SloshOptions.gain_scale", self.gain_scale, "None or a number in [0.5, 3] (rim gain / theory)",
                              ValueError)
        if self.zeta is not None and not (isinstance(self.zeta, (int, float)) and 0.0 <= self.zeta < 1.0):
            raise field_error("SloshOptions.zeta", self.zeta, "None or a damping ratio in [0, 1)", ValueError)
        if not isinstance(self.max_iterations, int) or self.max_iterations < 1:
            raise field_error("SloshOptions.max_iterations", self.max_iterations, "an integer >= 1", ValueError)
        if not (isinstance(self.mu_init, (int, float)) and 0.0 < self.mu_init < 1.0):
            raise field_error("SloshOptions.mu_init", self.mu_init, "a barrier parameter in (0, 1)", ValueError)

    def gain_at(self, fill: float) -> float:
        """The rim gain / theory used at ``fill`` (m)."""
        return calibrated_gain_scale(fill) if self.gain_scale is None else float(self.gain_scale)


THEORY = SloshOptions(omega_scales=(1.0,), gain_scale=1.0)
"""The linear theory alone: one model, the theory's frequency and rim gain."""
