"""The solver loop of the chosen method: ``opts.method`` = 'ip' (interior point, ``ip.py``) or
'al' (augmented Lagrangian, ``al.py``). Both return the shared ``types.SolverState``, so the
post-processing, the polish, the warm start and the sensitivities do not depend on the method.

``run`` is the whole loop in one program. ``start``, ``iterations`` and ``result`` are the same
loop in pieces, for a host loop that runs the iterations in chunks and reports progress
between them (``solve.py``): the iterates are those of ``run``, and no host callback sits
inside a compiled program, so every program can go into the persistent compilation cache."""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from .. import progress
from ..scenario.scenario import Scenario
from .al import al_iterations, al_start
from .ip import interior_start_constraints, ip_iterations, ip_result, ip_start
from .options import SolverOptions
from .types import Multipliers, SolverState

METHODS = ("ip", "al")


def _check_method(opts: SolverOptions) -> None:
    if opts.method not in METHODS:
        raise ValueError(f"SolverOptions.method = {opts.method!r} is invalid: one of {METHODS}")


def max_iterations(opts: SolverOptions) -> int:
    """The iteration cap of the chosen method (interior-point iterations or outer AL updates)."""
    _check_method(opts)
    return opts.ip.max_iterations if opts.method == "ip" else opts.al.max_outer


def start(scen: Scenario, s0, v0, lam0: Multipliers, rho0, opts: SolverOptions) -> Any:
    """The loop state before the first iteration. For 'ip' a start on the constraints' boundary
    (a previous optimum) is first moved inside by slowing it down (``ip.interior_start``)."""
    _check_method(opts)
    if opts.method == "al":
        return al_start(scen, s0, v0, lam0, rho0, opts)
    s0, v0, c0 = interior_start_constraints(scen, s0, v0)
    return ip_start(scen, s0, v0, lam0, rho0, opts, c0)


def iterations(scen: Scenario, carry: Any, stop_at, opts: SolverOptions) -> Any:
    """Iterations from the loop state ``carry`` until done, at the cap, or at ``stop_at``
    iterations ([] int, traced)."""
    if opts.method == "al":
        return al_iterations(scen, carry, stop_at, opts)
    return ip_iterations(scen, carry, stop_at, opts)


def state(carry: Any, opts: SolverOptions) -> SolverState:
    """The current iterate of a loop state."""
    return carry if opts.method == "al" else carry.st


def result(carry: Any, opts: SolverOptions, xp=jnp) -> SolverState:
    """The solver state handed on at the end of the loop (``xp``: ``jax.numpy`` in a program,
    ``numpy`` on the host)."""
    if opts.method == "al":
        return carry
    return ip_result(carry, xp)


def progress_line(before: Any, after: Any, opts: SolverOptions) -> str:
    """One line on the iteration run between the loop states ``before`` and ``after`` (host
    arrays): 'ip': the iterate evaluated in it (t_e, violation, KKT) and the barrier parameter
    after it; 'al': the iterate after the outer update and its penalty."""
    st = state(after, opts)
    n3 = 3 * np.shape(st.v)[1]  # t_e's column (extra states of stage dynamics come after it)
    if opts.method == "al":
        return (f"  outer {int(st.outer):3d}  inner {int(st.inner_total):4d}  t_e {float(np.asarray(st.s)[0, n3]):.6f} s  "
                f"violation {float(st.violation):.2e}  kkt {float(st.kkt):.2e}  rho {float(st.rho):.0e}  reg {float(st.reg):.0e}")
    st0 = state(before, opts)
    return (f"  iter {int(st0.outer):4d}  t_e {float(np.asarray(st0.s)[0, n3]):.6f} s  violation {float(st.violation):.2e}  "
            f"kkt {float(st.kkt):.2e}  mu {float(after.mu):.0e}  reg {float(st0.reg):.0e}")


def host_loop(steps: Callable, carry: Any, opts: SolverOptions, show: bool) -> Any:
    """The iterations as calls of a compiled program ``steps(carry, stop_at)`` (``iterations``)
    from the loop state ``carry`` until done or at the cap (``max_iterations``): one call up to
    the cap, or, with ``show``, one call per iteration and a progress line after each
    (``progress_line``). Both give the iterates of ``run``. Returns the loop state (host side)."""
    cap = max_iterations(opts)
    stop = np.asarray(cap, np.int32)
    while True:
        outer = int(state(carry, opts).outer)
        if bool(state(carry, opts).done) or outer >= cap:
            break
        if show:
            before = carry
            carry = steps(carry, np.asarray(outer + 1, np.int32))
            progress.update(progress_line(before, carry, opts))
        else:
            carry = steps(carry, stop)
    return jax.block_until_ready(carry)


def run(scen: Scenario, s0, v0, lam0: Multipliers, rho0, opts: SolverOptions) -> SolverState:
    """Solve from the iterate (s0, v0) with multipliers ``lam0`` and penalty ``rho0`` (the
    latter used by 'al' only), in one program. The active-set polish (``polish.py``) follows 'al'
    only: the interior point converges on its own, and the polish (a second Hessian assembly
    and dense KKT solves) would lengthen the compile."""
    return result(iterations(scen, start(scen, s0, v0, lam0, rho0, opts), max_iterations(opts), opts), opts)


__all__ = ["METHODS", "host_loop", "iterations", "max_iterations", "progress_line", "result", "run", "start", "state"]
