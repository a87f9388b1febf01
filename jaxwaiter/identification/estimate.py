"""Least-squares identification of the base parameters from measured joint torques.

Notation: S samples, n joints, r base parameters.

The measurement equation stacks tau(t_s) = W_b(q, qd, qdd)(t_s) p_b + noise over all samples.
Ordinary least squares first gives the residual of every joint; its variance

    sigma_j^2 = ||tau_j - W_b,j p_b||^2 / (S - r)

weights joint j's rows by 1 / sigma_j in a second, weighted least squares (the usual weighting
by joint noise level, Gautier 1997). The covariance of the estimate is (W_b^T Sigma^-1 W_b)^-1,
its diagonal the squared standard deviations.

Derivatives: when qd and qdd are not measured they come from q by a zero-phase Butterworth
low-pass (order 4, ``cutoff_hz``, forward-backward) and central differences; the measured
torques pass the same filter (parallel filtering, so both sides see the same attenuation), and
``edge`` samples at each end (filter transients) are dropped.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.signal

from .._pytree import pytree_dataclass, static_field
from ..errors import field_error
from ..model.robot import Robot
from .base import BaseParameters
from .regressor import stacked_regressor


@pytree_dataclass
class Derivatives:
    """Joint trajectories ready for the regressor (all [S, n], aligned with ``time`` [S])."""

    time: Any
    """[S] sample times (s)."""
    q: Any
    """[S, n] positions (rad or m)."""
    qd: Any
    """[S, n] speeds."""
    qdd: Any
    """[S, n] accelerations."""
    tau: Any
    """[S, n] measured torques (filtered like q when the derivatives were computed)."""
    filtered: bool = static_field(default=False)
    """True when qd, qdd came from filtering q."""


@pytree_dataclass
class Identification:
    """Identified base parameters with their uncertainty (numpy arrays)."""

    base: BaseParameters = static_field(default=None, compare=False, hash=False)
    """The base-parameter map the estimate refers to."""
    values: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[r] weighted least-squares estimate of p_b."""
    std: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[r] standard deviation of each base parameter."""
    sigma: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[n] torque noise level of each joint (residual std of the ordinary LS) (N m)."""
    residual_rms: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[n] RMS torque residual of each joint with the final estimate (N m)."""
    information: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[r, r] information matrix W_b^T Sigma^-1 W_b (the inverse covariance of ``values``)."""
    root_information: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[r, r] upper-triangular R of the QR of the weighted regressor, R^T R = ``information``:
    ||R (p_b - values)||^2 is how much the weighted squared residual grows at p_b."""
    chi2_min: float = static_field(default=np.nan)
    """Weighted squared residual at ``values``, sum over samples and joints of (res / sigma_j)^2."""
    cond: float = static_field(default=np.nan)
    """Condition number of the stacked base regressor of the data."""
    n_samples: int = static_field(default=0)
    """Samples used S."""

    @property
    def relative_std(self) -> np.ndarray:
        """[r] std / |value| (dimensionless; large: poorly identified)."""
        return self.std / np.maximum(np.abs(self.values), 1e-300)

    def predict(self, W) -> np.ndarray:
        """Torques [..., n] of the estimate for a standard regressor W [..., n, P]."""
        return self.base.base_regressor(W) @ self.values


def filtered_derivatives(time, q, tau, cutoff_hz: float = 10.0, edge: int | None = None) -> Derivatives:
    """qd, qdd from q [S, n] by a zero-phase low-pass and central differences (see the module
    docstring); ``tau`` [S, n] gets the same filter. Needs uniformly sampled ``time`` [S]."""
    t = np.asarray(time, float)
    q, tau = np.asarray(q, float), np.asarray(tau, float)
    if t.ndim != 1 or t.size < 20:
        raise field_error("time", f"{t.size} samples", "a 1-D column of at least 20 sample times")
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        raise field_error(f"time[{k + 1}]", float(t[k + 1]), f"increasing sample times (previous {t[k]!r})")
    h = float(np.mean(dt))
    if np.max(np.abs(dt - h)) > 1e-6 * h + 1e-9:
        raise field_error("time", f"steps from {dt.min():.6g} to {dt.max():.6g} s", "uniform sampling to filter q (or give qd_ and qdd_ columns)")
    fs = 1.0 / h
    if not 0 < cutoff_hz < 0.5 * fs:
        raise field_error("cutoff_hz", cutoff_hz, f"a frequency in (0, {0.5 * fs:g}) Hz, below the Nyquist frequency of {fs:g} Hz sampling")
    sos = scipy.signal.butter(4, cutoff_hz, fs=fs, output="sos")
    qf = scipy.signal.sosfiltfilt(sos, q, axis=0)
    tf = scipy.signal.sosfiltfilt(sos, tau, axis=0)
    qd = np.gradient(qf, h, axis=0)
    qdd = np.gradient(qd, h, axis=0)
    e = int(np.ceil(2.0 * fs / cutoff_hz)) if edge is None else int(edge)
    e = min(e, t.size // 4)
    sl = slice(e, t.size - e)
    return Derivatives(time=t[sl], q=qf[sl], qd=qd[sl], qdd=qdd[sl], tau=tf[sl], filtered=True)


def identify(robot: Robot, base: BaseParameters, data: Derivatives, regressor=None) -> Identification:
    """Weighted least squares of the base parameters from ``data`` (see the module docstring);
    ``regressor`` [S, n, P]: the stacked regressor of ``data`` when already computed."""
    S, n = np.shape(data.q)
    r = base.n_base
    if S * n <= r:
        raise field_error("samples", S, f"more than {r // n + 1} samples: {r} base parameters need {r} equations at least")
    W = np.asarray(stacked_regressor(robot, data.q, data.qd, data.qdd) if regressor is None else regressor)  # [S, n, P]
    Wb = base.base_regressor(W)  # [S, n, r]
    y = np.asarray(data.tau, float)
    A = Wb.reshape(-1, r)
    cond = float(np.linalg.cond(A))
    x_ols = np.linalg.lstsq(A, y.reshape(-1), rcond=None)[0]
    res = y - Wb @ x_ols  # [S, n]
    dof = max(S - r, 1)
    sigma = np.sqrt(np.sum(res**2, axis=0) / dof)
    sigma = np.maximum(sigma, 1e-12 * max(1.0, float(np.max(np.abs(y)))))
    w = (1.0 / sigma)[None, :]
    Aw = (Wb * w[:, :, None]).reshape(-1, r)
    yw = (y * w).reshape(-1)
    x, *_ = np.linalg.lstsq(Aw, yw, rcond=None)
    R = np.linalg.qr(Aw, mode="r")
    _, sv, vt = np.linalg.svd(Aw, full_matrices=False)
    cov = (vt.T / sv**2) @ vt
    std = np.sqrt(np.diag(cov))
    res = y - Wb @ x
    rms = np.sqrt(np.mean(res**2, axis=0))
    return Identification(
        base=base, values=x, std=std, sigma=sigma, residual_rms=rms, information=Aw.T @ Aw, root_information=R,
        chi2_min=float(np.sum((res * w) ** 2)), cond=cond, n_samples=S,
    )
