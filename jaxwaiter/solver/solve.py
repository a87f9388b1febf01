"""``jaxwaiter.solve``: scenario -> time-optimal ``Solution``.

Compiled solvers are cached by problem structure (the pytree structure of the scenario, the
shapes, and the options); every number is a traced input, so a second scenario with the same
structure reuses the compiled code. The programs are also stored as serialized StableHLO next
to JAX's persistent compilation cache (directory ``$JAXWAITER_CACHE_DIR``, default
``~/.cache/jaxwaiter/jax``), so a second process neither traces nor compiles them again
(``programs.py``).

``solve`` is the pipeline of ``functional.solve_jax`` (start -> iterations -> result ->
post-processing and final status -> ``Solution``) with each piece an ahead-of-time compiled,
cached program, plus host-side timings, progress and reason texts:

1. the start (``start.py``): the default start as the program ``init``, or the warm start
   from ``init``;
2. the iterations: the program ``start`` (``driver.start``), then a host loop over the program
   ``steps`` (``driver.iterations``), called with the iteration count at which to stop (a
   traced number): one call up to the cap, or, with ``SolverOptions.verbose = 1``, one call per
   iteration and a progress line after each (``jaxwaiter.progress``). Both run the same
   program, so they give the same iterates. From a warm start the method cannot start from
   (the loop state of ``start`` stopped, ``status.stopped_at_start``), ``start.fallback`` gives
   the default start and the iterations run again;
   The programs ``start`` and ``steps`` need only the structure of the start: once ``init``
   is traced (or read from the program store), ``start`` is traced too and ``steps`` compiles
   (or loads) in a background thread while ``init`` and ``start`` compile and run
   (``programs.outputs`` / ``programs.prefetch``); where no start is found, that compile goes
   on in the background and serves the next solve of the structure;
3. the result (``driver.result``; ``start.no_start_state`` where no start was found);
4. the program ``post`` (``postprocess.postprocess``), the final status
   (``status.final_status``, as in ``solve_jax``) and its reason (``reason.py``).

Between 3 and 4, an interior point with the Newton-Euler curvature at part of the nodes
(``ip.hessian_nodes`` < 1) that stopped without converging runs again from the same start with
it at every node (``ip.exact_retry``; the programs of those options), and its result is kept if
it converged.
"""

from __future__ import annotations

import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .. import progress
from ..problem import constraint_names, n_dof
from ..scenario.scenario import Scenario, load_scenario
from . import driver
from .dynamics import Linear
from .functional import solution, solve_jax
from .ip import structured_node_curvature
from .options import Hessian, Method, SolverOptions
from .postprocess import postprocess
from .programs import cached, enable_persistent_cache, outputs_cached, prefetch_cached, program_options
from .reason import FALLBACK, exact_retry_note, report, with_note
from .solution import Solution
from .staged import refuse_traced, solve_staged
from .start import Start, compiled_default_start, default_start, fallback, no_start_state, start_options, warm_start
from .status import Status, stopped_at_start
from .types import SolverState


def _is_traced(tree) -> bool:
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


class _HostRun:
    """The host side of one solve of ``scen``: its programs, compile and solve seconds, and the
    reason said of its start."""

    def __init__(self, scen: Scenario, opts: SolverOptions):
        self.scen, self.opts = scen, opts
        self.popts = program_options(opts)
        self.show = opts.verbose >= 1
        self.cacheable = opts.verbose < 2  # verbose 2: host callbacks inside the iterations
        self.compile_time = self.solve_time = 0.0
        self.reason = ""
        self.stop = np.asarray(driver.max_iterations(opts), np.int32)  # the steps program's iteration cap

    def default(self) -> Start:
        """``start.default_start`` (the program ``init``). Its output structure is known once it
        is traced (or read from the program store): the programs of the iterations start in the
        background before it compiles."""
        if self.cacheable:
            start_like = outputs_cached("init", default_start, (start_options(self.opts),), self.scen, show=self.show)
            if start_like is not None:
                self.prefetch_iterations(start_like.warm)
        start, self.reason, ct = compiled_default_start(self.scen, self.opts)
        self.compile_time += ct
        return start

    def iterations(self, start: Start) -> SolverState:
        """The solver state from ``start`` (``functional.iterate`` as the programs ``start`` and
        ``steps`` and the host loop): with ``opts.verbose`` >= 1 one iteration per call and a
        progress line after each (shown where ``progress.enabled()``); otherwise one call up to
        the iteration cap."""
        if not bool(start.check.feasible):
            return no_start_state(start)
        scen, w, stop = self.scen, start.warm, self.stop
        if self.cacheable:
            self.prefetch_iterations(w)
        start_exe, ct = cached("start", driver.start, (self.popts,), scen, *w, show=self.show, cacheable=self.cacheable)
        t0 = time.perf_counter()
        carry = start_exe(scen, *w)
        self.solve_time += time.perf_counter() - t0
        # the post-processing compiles in the background while the iterations compile and run:
        # its argument has the structure of the start's result
        self.prefetch_post(self.result(carry))
        steps_exe, ct2 = cached("steps", driver.iterations, (self.popts,), scen, carry, stop, show=self.show,
                                cacheable=self.cacheable)
        self.compile_time += ct + ct2
        t0 = time.perf_counter()
        carry = driver.host_loop(lambda c, k: steps_exe(scen, c, k), carry, self.opts, self.show and progress.enabled())
        self.solve_time += time.perf_counter() - t0
        return self.result(carry)

    def prefetch_iterations(self, w) -> None:
        """Trace (or read from the program store) the program ``start`` for the warm start ``w``
        (arrays or their structure) and make the program ``steps`` for its output structure in
        the background, compiled or loaded while the start compiles and runs."""
        carry_like = outputs_cached("start", driver.start, (self.popts,), self.scen, *w, show=self.show)
        if carry_like is not None:
            prefetch_cached("steps", driver.iterations, (self.popts,), self.scen, carry_like, self.stop)

    def result(self, carry) -> SolverState:
        """The solver state of a loop state (``driver.result`` on the host), as the arrays the
        program ``post`` takes."""
        st = driver.result(jax.tree_util.tree_map(np.asarray, carry), self.opts, np)
        return jax.tree_util.tree_map(jnp.asarray, st)

    def prefetch_post(self, st: SolverState) -> None:
        """Start the program ``post`` for states of the structure of ``st`` in the background."""
        prefetch_cached("post", postprocess, (self.opts.fine_factor,), self.scen, st)

    def post(self, st: SolverState) -> dict:
        """``postprocess.postprocess`` (the program ``post``)."""
        exe, ct = cached("post", postprocess, (self.opts.fine_factor,), self.scen, st, show=self.show)
        self.compile_time += ct
        return exe(self.scen, st)


def solve(scenario_or_problem: Any, *, options: SolverOptions | None = None, init: Solution | None = None,
          dynamics: Any = None) -> Solution:
    """Solve the time-optimal waiter-motion problem of a scenario.

    Args:
      scenario_or_problem: a ``Scenario`` (or a built-in name / TOML path).
      options: ``SolverOptions`` (defaults if None).
      init: a previous ``Solution`` of a problem with the same structure: warm start from its
        iterate, multipliers and penalty. Where the interior-point method cannot start from it
        (not strictly feasible for this scenario even slowed down), the default initial guess
        is used and ``solution.reason`` says so.
      dynamics: the stage dynamics: None (the problem's own triple integrator) or a
        ``solver.dynamics.Nonlinear`` step with extra states after t_e (interior point only,
        ``staged.py``): the start's extra states are its controls and final time rolled out
        through f, and ``solution.extra_states`` holds their trajectory.
    Returns a ``Solution``; check ``solution.status`` / ``solution.message``.

    Called with traced numbers (inside ``jax.jit``, ``jax.vmap``, ``jax.grad``), it runs the
    pure path ``functional.solve_jax``, so ``jax.grad(lambda mu: solve(with_params(scen,
    mu0=mu)).t_e)(0.5)`` differentiates the optimal time through the optimality conditions
    (``sensitivity.py``).
    """
    enable_persistent_cache()
    scen = scenario_or_problem
    nonlinear = dynamics is not None and not isinstance(dynamics, Linear)
    if isinstance(scen, Scenario) and _is_traced(scen):
        # inside jit / vmap / grad: the pure, differentiable path (no host steps)
        if nonlinear:
            refuse_traced(dynamics)

        return solve_jax(scen, options, init)
    if isinstance(scen, str):
        scen = load_scenario(scen)
    if not isinstance(scen, Scenario):
        raise TypeError(f"scenario_or_problem = {type(scen).__name__} is invalid: a Scenario, a built-in name or a TOML path")
    opts = options or SolverOptions()
    if nonlinear:
        return solve_staged(scen, opts, init, dynamics)
    run = _HostRun(scen, opts)
    # 1. the start
    if init is not None:
        n = n_dof(scen)
        if np.shape(init.s) != (scen.N + 1, 3 * n + 1):
            raise ValueError(f"init has state shape {np.shape(init.s)}; this scenario needs {(scen.N + 1, 3 * n + 1)}")
        start = warm_start(scen, init)  # re-impose the start state and roll out: a consistent warm start
    else:
        start = run.default()
    # 2. the iterations and 3. their result; from a warm start the interior point cannot start
    # from (not strictly feasible even slowed down: tighter friction, say), the default start
    st = run.iterations(start)
    if init is not None:
        start = fallback(not bool(stopped_at_start(st.status, st.outer)), start, run.default)
        if bool(start.fell_back):
            st = run.iterations(start)
    # the inexact Newton step stopped short: once more with the curvature at every node
    st, retry_note = _exact_retry(run, start, st)
    # 4. post-processing and the final status: never success with violated constraints, and
    # every stop at the cap says why
    post = run.post(st)
    status, reason = report(st.status, post, constraint_names(scen), scen.robot.joint_names, opts, run.reason,
                            started=bool(start.check.feasible), iterations=int(st.outer))
    if bool(start.fell_back):
        reason = with_note(reason, FALLBACK)
    if retry_note:
        reason = with_note(reason, retry_note)
    return solution(scen, st, post, status, reason, run.compile_time, run.solve_time)


def _exact_retry(run: _HostRun, start: Start, st: SolverState) -> tuple[SolverState, str]:
    """(state, note): where the interior point with the Newton-Euler curvature at part of the
    nodes stopped without converging from a feasible start (``ip.exact_retry``), the iterations
    again from ``start`` with it at every node; their state (iterations of both attempts
    counted) if they converged, else the first state; the note says what happened ("" where
    nothing was retried). ``run`` takes the second attempt's seconds."""
    opts, scen = run.opts, run.scen
    if (opts.method != Method.INTERIOR_POINT or opts.hessian != Hessian.EXACT or not opts.ip.exact_retry
            or opts.ip.hessian_nodes >= 1.0 or not structured_node_curvature(scen) or not bool(start.check.feasible)
            or int(st.status) != int(Status.MAX_ITERATIONS)):
        return st, ""
    second = _HostRun(scen, opts.with_ip(hessian_nodes=1.0))
    if run.show:
        progress.update("  solving again with the Newton-Euler curvature at every node", run.show)
    st2 = second.iterations(start)
    run.compile_time += second.compile_time
    run.solve_time += second.solve_time
    converged = int(st2.status) == int(Status.CONVERGED)
    note = exact_retry_note(int(st.outer), converged)
    if not converged:
        return st, note
    return st2._replace(outer=st2.outer + st.outer, inner_total=st2.inner_total + st.inner_total), note
