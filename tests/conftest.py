"""Test-suite-wide settings: an isolated cache, a non-interactive plot backend."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(autouse=True, scope="session")
def _isolated_cache(tmp_path_factory):
    """Every test session gets its own compliance cache unless a test sets another."""
    root = tmp_path_factory.mktemp("linkfea-cache")
    old = os.environ.get("LINKFEA_CACHE")
    os.environ["LINKFEA_CACHE"] = str(root)
    yield root
    if old is None:
        os.environ.pop("LINKFEA_CACHE", None)
    else:
        os.environ["LINKFEA_CACHE"] = old
