"""XLA compiler options for the programs that evaluate the OCP.

The OCP's Newton-Euler pass is written on components (``dynamics/newton_euler.py``), so its
derivative programs are large elementwise fusions. XLA:CPU's newer fusion emitters compile
these badly (paper scenario, N = 150, 151 nodes: Jacobians 26 ms instead of 5 ms, the exact
Hessian of the node constraints 31 s instead of 26 ms; ``scripts/profile_ip.py``); the classic
emitters do not. The options are per program (``jax.jit(..., compiler_options=...)``), so they
change nothing else in the user's process, and they are part of the persistent cache key.
"""

from __future__ import annotations

import jax

CPU_OPTIONS = {"xla_cpu_use_fusion_emitters": False}
"""Debug options for CPU compiles of the OCP's programs."""


def compiler_options() -> dict:
    """The options for the default backend (none off the CPU)."""
    return dict(CPU_OPTIONS) if jax.default_backend() == "cpu" else {}


def jit(fn, **kwargs):
    """``jax.jit`` with ``compiler_options()``: use it (``jaxwaiter.jit``) instead of ``jax.jit``
    around your own calls of ``solve`` / ``solve_jax`` on traced numbers (jit, vmap, grad
    through the solver): under plain ``jax.jit`` on the CPU the solver's Hessian program runs
    some 1000 times slower."""
    return jax.jit(fn, compiler_options=compiler_options(), **kwargs)
