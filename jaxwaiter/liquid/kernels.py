"""SPH smoothing kernel: Wendland C2 (Wendland 1995; Dehnen & Aly 2012), support radius 2h.

W(r, h) = alpha_d (1 - q/2)^4 (2 q + 1), q = r / h in [0, 2], alpha_2 = 7 / (4 pi h^2),
alpha_3 = 21 / (16 pi h^3). Its gradient is written without a division by r:
grad_i W(r_ij) = -5 alpha_d / h^2 (1 - q/2)^3 r_ij  (r_ij = x_i - x_j).
"""

from __future__ import annotations

import math

import jax.numpy as jnp


def kernel_norm(dim: int, h):
    """alpha_d of the Wendland C2 kernel in dim = 2 or 3 dimensions."""
    if dim == 2:
        return 7.0 / (4.0 * math.pi * h * h)
    if dim == 3:
        return 21.0 / (16.0 * math.pi * h**3)
    raise ValueError(f"kernel dimension dim = {dim} is invalid: 2 or 3")


def wendland_w(r, h, dim: int):
    """Kernel value W(r) for distances r [...] (0 beyond r = 2h)."""
    q = r / h
    t = jnp.maximum(1.0 - 0.5 * q, 0.0)
    return kernel_norm(dim, h) * t**4 * (2.0 * q + 1.0)


def wendland_grad_factor(r, h, dim: int):
    """F(r) with grad_i W = F(r) r_ij (F <= 0; 0 beyond r = 2h)."""
    q = r / h
    t = jnp.maximum(1.0 - 0.5 * q, 0.0)
    return -5.0 * kernel_norm(dim, h) / (h * h) * t**3
