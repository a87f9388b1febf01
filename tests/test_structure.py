"""The package's import graph: no import cycles, and the solver and studies packages import
each other's modules at the top of the file only (no import inside a function to hide a cycle).

Read from the source with ``ast`` (nothing is imported or compiled)."""

import ast
import os
import re

ROOT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "jaxwaiter")


def _modules() -> dict[str, str]:
    mods = {}
    for dirpath, _, files in os.walk(ROOT):
        for f in files:
            if f.endswith(".py"):
                path = os.path.join(dirpath, f)
                rel = os.path.relpath(path, os.path.dirname(ROOT))[:-3].replace(os.sep, ".")
                mods[rel[: -len(".__init__")] if rel.endswith(".__init__") else rel] = path
    return mods


def _targets(mods, module, node) -> list[str]:
    if isinstance(node, ast.ImportFrom):
        if node.level:
            parts = module.split(".")
            pkg = parts if mods[module].endswith("__init__.py") else parts[:-1]
            pkg = pkg[: len(pkg) - (node.level - 1)]
            base = ".".join(pkg + ([node.module] if node.module else []))
        else:
            base = node.module or ""
        return [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
    return [a.name for a in node.names]


def _graph():
    """(module -> modules imported at the top, module -> modules imported inside functions)."""
    mods = _modules()
    top, inner = {m: set() for m in mods}, {m: set() for m in mods}
    for m, path in mods.items():
        tree = ast.parse(open(path).read())
        at_top = set()
        for n in tree.body:
            for x in ast.walk(n) if isinstance(n, (ast.If, ast.Try, ast.Import, ast.ImportFrom)) else ():
                if isinstance(x, (ast.Import, ast.ImportFrom)):
                    at_top.add(x)
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                for t in _targets(mods, m, node):
                    if t in mods and t not in (m, "jaxwaiter"):  # the top package only re-exports
                        (top if node in at_top else inner)[m].add(t)
    return top, inner


def _cycles(graph) -> list[list[str]]:
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_package_has_no_import_cycle():
    top, inner = _graph()
    both = {m: top[m] | inner[m] for m in top}
    assert _cycles(both) == []


def test_solver_and_studies_import_the_package_at_the_top_only():
    _, inner = _graph()
    hidden = {m: sorted(inner[m]) for m in inner if m.startswith(("jaxwaiter.solver", "jaxwaiter.studies")) and inner[m]}
    assert hidden == {}


def test_the_checks_see_a_cycle_and_a_hidden_import():
    """The checks can fail: a made-up graph with a cycle and the real graph's solver modules."""
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    top, _ = _graph()
    assert "jaxwaiter.solver.kkt" in top["jaxwaiter.solver.polish"]  # the parser reads relative imports


IP = os.path.join(ROOT, "solver", "ip.py")
LONGEST_FUNCTION = 80
"""Most lines of one function of the interior point (its iteration is split into named steps)."""


def _long_functions(source: str, limit: int) -> dict[str, int]:
    """{name: lines} of the functions (nested ones included) longer than ``limit`` lines."""
    return {n.name: n.end_lineno - n.lineno + 1 for n in ast.walk(ast.parse(source))
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.end_lineno - n.lineno + 1 > limit}


def test_the_interior_point_is_split_into_short_named_steps():
    source = open(IP).read()
    assert _long_functions(source, LONGEST_FUNCTION) == {}
    # every step the module docstring lists (1. ``linearise``, ..., a. ``newton_direction``)
    # is a function of the module, and it documents itself
    tree = ast.parse(source)
    functions = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}
    doc = ast.get_docstring(tree)
    steps = re.findall(r"^\s*(?:\d+\.|[a-z]\.)\s+``(\w+)``", doc, flags=re.M)
    assert len(steps) >= 7
    assert [s for s in steps if s not in functions or not ast.get_docstring(functions[s])] == []


def test_the_length_check_sees_a_long_function():
    body = "\n".join(f"        x{i} = {i}" for i in range(LONGEST_FUNCTION))
    assert _long_functions(f"def f():\n    def g():\n{body}\n", LONGEST_FUNCTION) == {"f": LONGEST_FUNCTION + 2, "g": LONGEST_FUNCTION + 1}


def _functions_and_calls():
    """(function name -> modules defining it, function name -> modules calling it) of the package."""
    defs, calls = {}, {}
    for m, path in _modules().items():
        for n in ast.walk(ast.parse(open(path).read())):
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
                defs.setdefault(n.name, []).append(m)
            elif isinstance(n, ast.Call):
                f = n.func
                name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
                calls.setdefault(name, set()).add(m)
    return defs, calls


def test_every_solve_path_shares_one_start_fallback_and_final_status():
    """One definition of the default start, the warm start, its fallback, the state without a
    start and the final status rule (``solver.start``, ``solver.status``), used by ``solve``,
    ``solve_jax``, the sensitivities and the case pool instead of written again."""
    defs, calls = _functions_and_calls()
    one = ("default_start", "warm_start", "fallback", "no_start_state", "or_no_start", "solve_start", "stopped_at_start",
           "final_status", "no_start_status", "start_failure")
    assert {name: defs.get(name) for name in one if len(defs.get(name, [])) != 1} == {}
    # the initial guess and the start's multipliers are made in the default start only
    assert calls["initial_guess"] == {"jaxwaiter.solver.start"}
    assert calls["zero_multipliers"] == {"jaxwaiter.solver.start"}
    # the warm-start fallback: the traced path and the host path call the one rule
    assert {"jaxwaiter.solver.start", "jaxwaiter.solver.solve", "jaxwaiter.studies.sensitivities"} <= calls["fallback"]
    # the final status: solve_jax's pipeline and the host's report
    assert {"jaxwaiter.solver.functional", "jaxwaiter.solver.reason"} <= calls["final_status"]
    assert {"jaxwaiter.solver.solve", "jaxwaiter.solver.staged", "jaxwaiter.studies.pool"} <= calls["report"]
