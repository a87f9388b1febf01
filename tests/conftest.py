"""Strict test configuration: float64, no implicit rank promotion."""

import os
import tempfile

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# One persistent compilation cache for the whole test session, in a fresh scratch directory
# (never the user's ~/.cache, so every run compiles from nothing): the CLI subprocesses, the
# notebook kernels and later test files load the solver programs that the in-process
# tests compiled instead of compiling them again. Set before any worker or subprocess starts,
# so they all inherit it; the process that made it removes it at the end.
if "JAXWAITER_CACHE_DIR" not in os.environ:
    os.environ["JAXWAITER_CACHE_DIR"] = tempfile.mkdtemp(prefix="jaxwaiter-test-cache-")
    os.environ["JAXWAITER_TEST_CACHE_OWNER"] = str(os.getpid())

# The OCP's programs (the solver, its derivatives) are compiled at XLA:CPU's backend
# optimisation level 0 (``jaxwaiter._xla``): the suite compiles many programs and runs each
# briefly, and level 0 compiles them about a third faster with the same results.
os.environ.setdefault("JAXWAITER_CPU_OPT_LEVEL", "0")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import jaxwaiter  # noqa: E402,F401


def pytest_report_header(config):
    from jaxwaiter import _cache

    return (f"jaxwaiter compilation cache: {os.environ['JAXWAITER_CACHE_DIR']}; vm.max_map_count = {_cache.map_limit()}, "
            f"compiled programs kept under {_cache.info()['budget']} mappings")


def pytest_sessionfinish(session, exitstatus):
    if os.environ.get("JAXWAITER_TEST_CACHE_OWNER") == str(os.getpid()):
        import shutil

        shutil.rmtree(os.environ["JAXWAITER_CACHE_DIR"], ignore_errors=True)


ROBOTS = [("rx160", "tray"), ("ur5e", "tray"), ("panda", "tray")]


@pytest.fixture(params=ROBOTS, ids=[r[0] for r in ROBOTS])
def robot_case(request):
    """(name, ee_link, Robot) for every built-in arm, with a non-trivial tray offset."""
    name, ee = request.param
    robot = jaxwaiter.load_robot(name, ee_link=ee, tray_offset=([0.01, -0.02, 0.015], [0.05, -0.1, 0.3]))
    return name, ee, robot


def random_state(rng, robot, scale=1.0):
    """A random non-trivial (q, qd, qdd) inside the joint ranges."""
    lo = np.where(np.isfinite(robot.q_min), robot.q_min, -3.0)
    hi = np.where(np.isfinite(robot.q_max), robot.q_max, 3.0)
    q = rng.uniform(np.maximum(lo, -3.0), np.minimum(hi, 3.0))
    qd = scale * rng.uniform(-2.0, 2.0, robot.n_joints)
    qdd = scale * rng.uniform(-6.0, 6.0, robot.n_joints)
    return q, qd, qdd


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop every compiled program after each test file, so that the worker's memory and memory
    mappings do not grow with the files it ran (a compiled solver holds hundreds of MB and 6,000 to
    22,000 mappings; README, "Memory mappings"). The next file loads what it needs again from the
    session's persistent compilation cache."""
    yield
    from jaxwaiter import _cache

    _cache.clear()
