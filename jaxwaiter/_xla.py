"""XLA compiler options for the programs that evaluate the OCP.

The OCP's Newton-Euler pass is written on components (``dynamics/newton_euler.py``), so its
derivative programs are large elementwise fusions. XLA:CPU's newer fusion emitters compile
these badly (paper scenario, N = 150, 151 nodes: Jacobians 26 ms instead of 5 ms, the exact
Hessian of the node constraints 31 s instead of 26 ms; ``scripts/profile_ip.py``); the classic
emitters do not. The options are per program (``jax.jit(..., compiler_options=...)``), so they
change nothing else in the user's process, and they are part of the persistent cache key.

``JAXWAITER_CPU_OPT_LEVEL`` (environment, 0-3; unset: XLA's default, 2) sets XLA:CPU's backend
optimisation level of these programs: level 0 compiles the paper solve about a third faster
(CLI ``solve paper --N 30``: 141 s of CPU time instead of 214, the same optimum to the last
digit) and runs its iterations several times slower; worth it where programs are compiled once
and run briefly (the test suite sets it), not for sweeps or repeated solves.
"""

from __future__ import annotations

import os

import jax

from .errors import JaxwaiterError

CPU_OPTIONS = {"xla_cpu_use_fusion_emitters": False}
"""Debug options for CPU compiles of the OCP's programs."""


def compiler_options() -> dict:
    """The options for the default backend (none off the CPU)."""
    if jax.default_backend() != "cpu":
        return {}
    opts = dict(CPU_OPTIONS)
    level = os.environ.get("JAXWAITER_CPU_OPT_LEVEL", "").strip()
    if level:
        if level not in ("0", "1", "2", "3"):
            raise JaxwaiterError(f"JAXWAITER_CPU_OPT_LEVEL = {level!r} is invalid: one of 0, 1, 2, 3 (XLA:CPU backend optimisation level)")
        opts["xla_backend_optimization_level"] = int(level)
    return opts


def run_once_options() -> dict:
    """``compiler_options()`` for a program evaluated once (a solve's start and post-processing,
    the scenario loader's rest check): on the CPU at XLA's backend optimisation level 0, quicker
    to compile and slower to run (paper scenario, N = 150: the post-processing compiles in 5.7 s
    instead of 8.5 s and runs in 8.8 ms instead of 2.9 ms; docs/benchmarks.md)."""
    opts = compiler_options()
    if jax.default_backend() == "cpu":
        opts["xla_backend_optimization_level"] = 0
    return opts


def jit(fn, **kwargs):
    """``jax.jit`` with ``compiler_options()``: use it (``jaxwaiter.jit``) instead of ``jax.jit``
    around your own calls of ``solve`` / ``solve_jax`` on traced numbers (jit, vmap, grad
    through the solver): under plain ``jax.jit`` on the CPU the solver's Hessian program runs
    some 1000 times slower."""
    return jax.jit(fn, compiler_options=compiler_options(), **kwargs)
