"""The README's layout table ("What it does") matches the package tree: every module and package of
``linkfea/`` is named there, and every ``linkfea/...`` path the table names exists (issue #8)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).parents[1]


def _table_paths() -> set[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## What it does"):text.index("## Using it")]
    named = set()
    for row in section.splitlines():
        if not row.startswith("|"):
            continue
        cell = row.split("|")[2]
        named |= set(re.findall(r"`(linkfea/[^`]+)`", cell))
        # submodules listed in brackets after a package: (`a.py` ..., `_engines/`)
        pkg = re.match(r"\s*`(linkfea/[^`]+/)`", cell)
        if pkg:
            named |= {pkg.group(1) + m for m in re.findall(r"`([\w.]+/?)`", cell.split("(", 1)[-1])
                      if not m.startswith("linkfea")} if "(" in cell else set()
    return named


def test_every_module_is_in_the_table():
    named = _table_paths()
    top = sorted(p for p in (ROOT / "linkfea").iterdir()
                 if (p.suffix == ".py" and p.name != "__init__.py") or (p.is_dir() and (p / "__init__.py").exists()))
    missing = [p.name for p in top
               if f"linkfea/{p.name}" + ("/" if p.is_dir() else "") not in named]
    assert missing == [], f"not in the README's layout table: {missing}"


def test_every_path_in_the_table_exists():
    missing = [p for p in _table_paths() if not (ROOT / p.rstrip("/")).exists()]
    assert missing == [], f"named in the README's layout table but not in the tree: {missing}"


def test_a_package_that_lists_its_modules_lists_them_all():
    named = _table_paths()
    parents = {p.rstrip("/").rsplit("/", 1)[0] + "/" for p in named}
    listing = parents - {"linkfea/"}   # packages whose modules the table lists in brackets
    missing = []
    for pkg in sorted(listing):
        for f in sorted((ROOT / pkg).iterdir()):
            rel = f"{pkg}{f.name}" + ("/" if f.is_dir() else "")
            if (f.suffix == ".py" and f.name != "__init__.py" or f.is_dir() and (f / "__init__.py").exists()) \
                    and rel not in named:
                missing.append(rel)
    assert missing == [], f"not in their package's list in the README's layout table: {missing}"
