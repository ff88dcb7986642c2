"""The module import graph of linkfea (walked with ``ast``, function-local imports included).

A module-level or function-local ``import`` of another linkfea module is an arrow; a cycle of arrows
is a circle the issue "one house" removes.  Function-local imports are allowed only for genuinely
optional or heavy dependencies and carry a ``# lazy: <reason>`` comment.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1] / "linkfea"

#: The modules of the VJM / report side (assemble, report, the assembly stages of the pipeline, the
#: one home of the conventions and the comparisons, the CLI's assemble/run commands).
VJM_SIDE = ("linkfea.assemble", "linkfea.report", "linkfea.pipeline.machines", "linkfea.pipeline.chains",
            "linkfea.pipeline.results", "linkfea.pipeline.shares", "linkfea.conventions", "linkfea.compare",
            "linkfea.summary")


def _modules() -> dict[str, Path]:
    out = {}
    for f in ROOT.rglob("*.py"):
        parts = list(f.relative_to(ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def _targets(mod: str, is_pkg: bool, node, mods) -> set[str]:
    """linkfea modules named by one import statement (``from . import x`` names x, not the package)."""
    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    else:
        m = ".".join(base[:len(base) - node.level + 1] + ([node.module] if node.module else [])) if node.level \
            else node.module
        subs = [f"{m}.{a.name}" for a in node.names if f"{m}.{a.name}" in mods]
        names = subs if subs and len(subs) == len(node.names) else [m]
    out = set()
    for n in names:
        while n and n not in mods:
            n = n.rpartition(".")[0]
        if n and n != mod and n.split(".")[0] == "linkfea":
            out.add(n)
    return out


def _graph():
    mods = _modules()
    graph, local = {}, []
    for m, f in mods.items():
        text = f.read_text(encoding="utf-8")
        tree = ast.parse(text)
        graph[m] = set()
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                graph[m] |= _targets(m, f.name == "__init__.py", node, mods)
        lines = text.splitlines()
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for sub in ast.walk(fn):
                    if isinstance(sub, (ast.Import, ast.ImportFrom)):
                        local.append((m, sub.lineno, _with_reason(lines, sub.lineno - 1)))
    return graph, local


def _with_reason(lines: list[str], i: int) -> str:
    """The import at line ``i`` with the ``# lazy:`` comment that covers it, if any: on its own line, or a
    comment line directly above the run of import lines it belongs to."""
    j = i
    while j > 0 and lines[j - 1].strip().startswith(("import ", "from ")):
        j -= 1
    above = lines[j - 1].strip() if j > 0 else ""
    return lines[i] + ("  " + above if above.startswith("# lazy:") else "")


def _cycles(graph) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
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

    for v in graph:
        if v not in index:
            visit(v)
    return out


def _ours(m: str) -> bool:
    return any(m == p or m.startswith(p + ".") for p in VJM_SIDE)


def test_the_walker_finds_a_circle():
    # the check can fail: a two-module circle and a three-module one are found, a chain is not
    assert _cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": set()}) == []


def test_no_circle_through_the_vjm_and_report_modules():
    graph, _ = _graph()
    bad = [c for c in _cycles(graph) if any(_ours(m) for m in c)]
    assert bad == [], bad


def test_no_circle_anywhere():
    graph, _ = _graph()
    assert _cycles(graph) == []


def test_function_local_imports_say_why():
    _, local = _graph()
    bad = [(m, n, line.strip()) for m, n, line in local if "# lazy:" not in line]
    assert bad == [], bad
