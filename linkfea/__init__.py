"""linkfea: link compliance by FEA, beam and multi-beam models, and manipulator
stiffness by the virtual joint method (Pashkevich, Chablat & Wenger).

Conventions (units, wrench/twist order, link frame) are stated once in
:mod:`linkfea.conventions`.
"""

import importlib
from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("linkfea")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

# The function shadows its module's name on purpose: ``linkfea.characterise(path, **overrides)``.
# Reach the module itself with ``from linkfea.characterise import ...`` or
# ``importlib.import_module("linkfea.characterise")``.
from .characterise import LinkResult, characterise, load_compliance  # noqa: E402, F401

_LAZY = {
    "load_link": ("linkfea.spec", "load_link"),
    "LinkSpec": ("linkfea.spec", "LinkSpec"),
    "Cache": ("linkfea.cache", "Cache"),
    "converge": ("linkfea.convergence", "converge"),
}


def __getattr__(name):
    """Lazy exports (``load_link``, ``LinkSpec``, ``Cache``, ``converge``)."""
    if name in _LAZY:
        mod, attr = _LAZY[name]
        return getattr(importlib.import_module(mod), attr)
    raise AttributeError(f"module 'linkfea' has no attribute {name!r}")
