"""Every ``benchmarks/*.py`` script imports only names linkfea has.

Reference: the package itself — each ``from linkfea... import name`` (and ``import linkfea...``) of a
script, read from its syntax tree without running it (several scripts do their work at import), must
resolve: the module imports and has the attribute.  A renamed or removed function otherwise breaks a
benchmark silently (``table1_reading.py`` imported a removed ``rot3`` until session 6).
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
from pathlib import Path

import pytest

SCRIPTS = sorted((Path(__file__).resolve().parents[1] / "benchmarks").glob("*.py"))


def _linkfea_imports(path):
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").split(".")[0] == "linkfea":
            yield node.module, [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "linkfea":
                    yield a.name, []


def test_there_are_benchmarks():
    assert len(SCRIPTS) >= 10


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_benchmark_imports_resolve(script):
    for module, names in _linkfea_imports(script):
        mod = importlib.import_module(module)
        missing = [n for n in names if n != "*" and not hasattr(mod, n)
                   and not (hasattr(mod, "__path__") and importlib.util.find_spec(f"{module}.{n}"))]
        assert not missing, f"{script.name}: {module} has no {missing}"
