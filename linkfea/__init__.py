"""linkfea: link compliance by FEA, beam and multi-beam models, and manipulator
stiffness by the virtual joint method (Pashkevich, Chablat & Wenger).

Conventions (units, wrench/twist order, link frame) are stated once in
:mod:`linkfea.conventions`.
"""

from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("linkfea")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"
