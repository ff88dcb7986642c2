"""Where linkfea finds its bundled data and keeps its cache.

``data/``
    The repository's top-level ``data/`` folder next to the ``linkfea``
    package (materials, reference tables, bundled compliance entries);
    overridden by the environment variable ``LINKFEA_DATA``.
cache
    ``--cache DIR`` on the command line, else ``LINKFEA_CACHE``, else the
    per-user cache folder of :mod:`platformdirs` (``~/.cache/linkfea`` on Linux).
"""

from __future__ import annotations

import os
from pathlib import Path

import platformdirs

#: Environment variable overriding the data folder.
DATA_ENV = "LINKFEA_DATA"
#: Environment variable overriding the cache folder.
CACHE_ENV = "LINKFEA_CACHE"


def repo_root() -> Path:
    """The folder holding the ``linkfea`` package (the repository root in a source checkout)."""
    return Path(__file__).resolve().parent.parent


def data_dir() -> Path:
    """The data folder: ``$LINKFEA_DATA`` if set, else ``<repo>/data``."""
    env = os.environ.get(DATA_ENV)
    return Path(env).expanduser() if env else repo_root() / "data"


def materials_file() -> Path:
    """The material table, ``<data>/materials.toml``."""
    return data_dir() / "materials.toml"


def bundled_compliance_dir() -> Path:
    """Read-only store of precomputed compliance entries shipped in ``<data>/compliance``."""
    return data_dir() / "compliance"


def cache_dir(explicit: str | os.PathLike | None = None) -> Path:
    """The user cache folder: ``explicit``, else ``$LINKFEA_CACHE``, else the platformdirs default."""
    if explicit:
        return Path(explicit).expanduser()
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    return Path(platformdirs.user_cache_dir("linkfea", appauthor=False))
