"""Post-processing of SPH records: oscillation frequency of a signal (least-squares fit)."""

from __future__ import annotations

import numpy as np


def damped_sine_frequency(t, y) -> float:
    """Frequency (Hz) of y(t) ~ c + A exp(-lam t) cos(2 pi f t + phi), fitted by least squares
    (initial f from the extrema spacing). Raises ValueError when y does not oscillate."""
    from scipy.optimize import curve_fit  # only this fit needs SciPy; the SPH runs without it

    t = np.asarray(t, float)
    y = np.asarray(y, float)
    yc = y - y.mean()
    ext = np.where((yc[1:-1] - yc[:-2]) * (yc[2:] - yc[1:-1]) < 0)[0] + 1
    if len(ext) < 2:
        raise ValueError("signal does not oscillate in the window: fewer than two extrema")
    f0 = 0.5 / np.mean(np.diff(t[ext]))

    def model(tt, c, a, lam, f, phi):
        return c + a * np.exp(-lam * (tt - t[0])) * np.cos(2 * np.pi * f * (tt - t[0]) + phi)

    a0 = 0.5 * (y.max() - y.min())
    best = None
    for phi in np.linspace(0, 2 * np.pi, 8, endpoint=False):
        try:
            p, _ = curve_fit(model, t, y, p0=(y.mean(), a0, 1.0, f0, phi), maxfev=4000)
        except RuntimeError:
            continue
        res = np.sum((model(t, *p) - y) ** 2)
        if best is None or res < best[0]:
            best = (res, p)
    if best is None:
        raise ValueError("damped-sine fit did not converge")
    return float(abs(best[1][3]))
