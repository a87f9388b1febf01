"""Numerical configuration.

jaxwaiter computes in float64: the solver's KKT tests and the comparisons against MuJoCo need
it. Importing the package switches JAX's x64 mode on (a configuration flag; no computation
runs at import). Set ``JAXWAITER_NO_X64=1`` to leave JAX's setting untouched (then arrays are
float32 and accuracy claims do not hold). Where float32 is used on purpose (MJX rollouts on a
GPU), the module says so.
"""

import os

import jax


def enable_x64() -> None:
    """Turn on float64 in JAX unless ``JAXWAITER_NO_X64`` is set."""
    if not os.environ.get("JAXWAITER_NO_X64"):
        jax.config.update("jax_enable_x64", True)


G_REF = 9.81
"""Reference gravity (m/s^2) that scales the cup margins (forces by m G_REF)."""
