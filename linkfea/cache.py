"""Content-addressed store of link compliance results.

Key
    ``sha256`` of the canonical JSON of the link spec's result-determining part
    (:meth:`linkfea.spec.LinkSpec.canonical`: family, parameters, E and nu, mesh
    options, reference model and its settings), :data:`SCHEMA_VERSION`, the
    versions of the libraries that change results and a fingerprint of linkfea's
    own source tree (:func:`source_fingerprint`, :func:`library_versions`), and the solver
    backend that will run (:func:`solver_backend`).
Entry
    A directory ``<root>/<key>/`` with ``payload.json`` (matrices as 6×6 lists
    in round-trip float precision, the spec, frame, quality, mesh figures,
    timings, provenance) and ``payload.sha256`` (hex digest of the payload
    bytes); optional artifacts beside them (``surface.npz``: the link's surface and
    unit-load fields for the report's pictures, :mod:`linkfea.linksurface`) whose
    digests the payload records (``payload["artifacts"]``), so the one checksum covers
    them; read by :meth:`Cache.artifact`.  A payload whose digest does not match, or whose recorded key
    material (``provenance.key_material``) does not hash to its folder's name,
    is never served: it is logged, removed and recomputed.
Atomicity
    :meth:`Cache.put` writes into a fresh ``<root>/.tmp-*`` directory, fsyncs
    the files and the directory, then ``os.replace``-s it into place; an
    exception on the way removes the temporary directory, and a killed
    writer's leftovers (``.tmp-*``) are never listed or served and are removed
    by :meth:`Cache.verify` and :meth:`Cache.clear`.
Stores
    The user cache (read-write) is consulted first, then read-only bundled
    stores (``<data>/compliance``, :func:`linkfea.paths.bundled_compliance_dir`).

The hit path imports neither gmsh nor scikit-fem nor the solver.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import os
import shutil
import tempfile
import time
import warnings
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version as _dist_version
from importlib.util import find_spec
from pathlib import Path
from typing import Any, Callable, Mapping

from .errors import CacheError, InputError, LinkfeaWarning
from .paths import bundled_compliance_dir, cache_dir
from .spec import DIRECT_BACKENDS, SOLVER_DISTRIBUTIONS, canonical_json

logger = logging.getLogger(__name__)

#: Bumped whenever the payload layout or the meaning of a computed number changes.
SCHEMA_VERSION = 1
#: Distributions whose versions enter the key (they change computed numbers).
KEY_LIBRARIES = ("linkfea", "gmsh", "scikit-fem", "numpy", "scipy")

_PAYLOAD = "payload.json"
_DIGEST = "payload.sha256"
_TMP_PREFIX = ".tmp-"
#: Temporary directories older than this (s) are a killed writer's leftovers.
STALE_SECONDS = 3600.0


class CacheWarning(LinkfeaWarning):
    """A cache entry was corrupt (removed and recomputed) or could not be written."""


def _version(dist: str) -> str | None:
    try:
        return _dist_version(dist)
    except PackageNotFoundError:
        return None


def solver_backend(requested: str = "auto") -> str:
    """The sparse solver :func:`linkfea.solve.solve_unit_loads` will use, without importing it or
    the solve stage: ``"auto"`` is the first of :data:`linkfea.spec.DIRECT_BACKENDS` whose module
    is installed (PARDISO, else CHOLMOD, else scipy).

    (From :data:`linkfea.solve.PMG_AUTO_DOFS` free DOFs on, ``"auto"`` runs ``"pmg"`` with this
    backend on its coarse level: a function of the spec, so the key stays that of the backend.)
    """
    if requested != "auto":
        return requested
    return next(name for name, module, _ in DIRECT_BACKENDS if find_spec(module) is not None)


#: Parts of the package that only present results (terminal summaries, reports, sweep outputs):
#: no computed number depends on them.  Paths relative to the package; a folder ends in ``/``.
PRESENTATION = ("cli.py", "summary.py", "convergence_summary.py", "report/", "sweep/report.py",
                "sweep/results.py")
#: Parts of the package that cannot change a cached result (a link compliance or a beam model):
#: :data:`PRESENTATION`, and the consumers of link compliances downstream of the cache
#: (``compare.py``, ``assemble/``, ``pipeline/``, ``sweep/``, ``calibrate/``).
FINGERPRINT_EXCLUDED = PRESENTATION + ("compare.py", "assemble/", "pipeline/", "sweep/", "calibrate/")


def fingerprint_sources(root: str | os.PathLike, exclude: tuple[str, ...] = FINGERPRINT_EXCLUDED) -> list[Path]:
    """The source files the fingerprint hashes: every ``*.py`` under the package folder ``root``
    (recursively) except ``exclude`` (default :data:`FINGERPRINT_EXCLUDED`), sorted by relative path."""
    root = Path(root)
    out = []
    for f in sorted(root.rglob("*.py")):
        rel = f.relative_to(root).as_posix()
        if "__pycache__" in rel or any(rel == x or (x.endswith("/") and rel.startswith(x))
                                       for x in exclude):
            continue
        out.append(f)
    return out


def source_fingerprint(root: str | os.PathLike | None = None, *,
                       exclude: tuple[str, ...] = FINGERPRINT_EXCLUDED) -> str:
    """sha256 over linkfea's own result-determining source files (:func:`fingerprint_sources`).

    The rule: every module of the package can change a cached compliance or beam model (a
    module the link stage imports today, or one a later edit makes it import) except those
    listed in :data:`FINGERPRINT_EXCLUDED`, which only present or consume results.  An
    editable install keeps its version number while its code changes; this keys the cache on
    the code itself so that a changed mesher, solver, fit, family, convention or model never
    serves an old result.  For the installed package (``root=None``) it is computed once per
    process, i.e. for the code this process runs.  A result that also depends on the assembly
    (a sweep's design row) passes ``exclude=PRESENTATION``.
    """
    if root is None:
        return _package_fingerprint(tuple(exclude))
    root = Path(root)
    h = hashlib.sha256()
    for f in fingerprint_sources(root, exclude):
        h.update(f.relative_to(root).as_posix().encode() + b"\0")
        h.update(f.read_bytes())
    return h.hexdigest()


@functools.lru_cache(maxsize=4)
def _package_fingerprint(exclude: tuple[str, ...]) -> str:
    return source_fingerprint(Path(__file__).resolve().parent, exclude=exclude)


def library_versions(solver: str = "auto") -> dict[str, str | None]:
    """Versions of the libraries that change results, linkfea's source fingerprint, and the solver
    backend (with its distribution's version)."""
    backend = solver_backend(solver)
    out = {name: _version(name) for name in KEY_LIBRARIES}
    out["linkfea-source"] = source_fingerprint()
    dist = SOLVER_DISTRIBUTIONS.get(backend)
    if dist and dist not in out:
        out[dist] = _version(dist)
    out["solver"] = backend
    return out


def key_material(spec, *, solver: str = "auto", schema: int = SCHEMA_VERSION,
                 versions: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """What the key hashes, as a dict (for ``cache show`` and for tests)."""
    return {
        "schema": schema,
        "spec": spec.canonical(),
        "versions": dict(library_versions(solver) if versions is None else versions),
    }


def cache_key(spec, *, solver: str = "auto", schema: int = SCHEMA_VERSION,
              versions: Mapping[str, Any] | None = None) -> str:
    """The hex sha256 key of a :class:`linkfea.spec.LinkSpec` (see the module docstring)."""
    return key_of(key_material(spec, solver=solver, schema=schema, versions=versions))


def key_of(material: Mapping[str, Any]) -> str:
    """The hex sha256 of the canonical JSON of a :func:`key_material` dict."""
    return hashlib.sha256(canonical_json(material).encode("ascii")).hexdigest()


@dataclass(frozen=True)
class EntryInfo:
    """One line of :meth:`Cache.list`."""

    key: str
    store: str
    name: str
    family: str
    model: str
    created: str
    bytes: int
    mesh: str = "?"


@dataclass(frozen=True)
class VerifyReport:
    """What :meth:`Cache.verify` found: good keys, corrupt keys (removed if writable), stale temp dirs."""

    ok: tuple[tuple[str, str], ...]
    corrupt: tuple[tuple[str, str, str], ...]
    removed_temp: tuple[str, ...]

    @property
    def clean(self) -> bool:
        return not self.corrupt


def _encode(payload: Mapping[str, Any]) -> bytes:
    return json.dumps(payload, sort_keys=True, indent=1, allow_nan=False).encode("utf-8")


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def _is_key(name: str) -> bool:
    return len(name) == 64 and all(c in "0123456789abcdef" for c in name)


class Cache:
    """A directory store of compliance payloads (shape of trimesh's ``DiskCache``).

    Parameters
    ----------
    root
        The writable store; created on first write.
    bundled
        Read-only stores consulted after ``root`` (default: the bundled
        ``<data>/compliance`` folder if it exists).  Pass ``()`` for none.
    """

    def __init__(self, root: str | os.PathLike, *, bundled: tuple[str | os.PathLike, ...] | None = None):
        self.root = Path(root)
        if bundled is None:
            b = bundled_compliance_dir()
            bundled = (b,) if b.is_dir() else ()
        self.bundled = tuple(Path(b) for b in bundled)

    def __repr__(self) -> str:
        return f"Cache({str(self.root)!r}, bundled={tuple(map(str, self.bundled))!r})"

    # -- reading ----------------------------------------------------------------------------------
    def _read(self, entry: Path) -> dict[str, Any]:
        """The payload of an entry directory; CacheError if missing or corrupt."""
        try:
            data = (entry / _PAYLOAD).read_bytes()
            digest = (entry / _DIGEST).read_text().strip()
        except OSError as exc:
            raise CacheError(f"{entry}: incomplete entry ({exc.strerror or exc})") from None
        if hashlib.sha256(data).hexdigest() != digest:
            raise CacheError(f"{entry}: checksum mismatch")
        try:
            payload = json.loads(data)
        except ValueError as exc:
            raise CacheError(f"{entry}: unreadable payload ({exc})") from None
        if payload.get("key") != entry.name:
            raise CacheError(f"{entry}: payload is for key {payload.get('key')!r}")
        km = payload.get("provenance", {}).get("key_material") if isinstance(payload, dict) else None
        if km is not None and key_of(km) != entry.name:
            raise CacheError(f"{entry}: the key does not match the inputs recorded in the entry")
        return payload

    def get(self, key: str) -> dict[str, Any] | None:
        """The payload stored under ``key`` or ``None``.

        A corrupt entry in the user store is logged as a warning and removed;
        one in a bundled store is skipped with a warning.
        """
        for store, writable in [(self.root, True)] + [(b, False) for b in self.bundled]:
            entry = store / key
            if not entry.is_dir():
                continue
            try:
                payload = self._read(entry)
            except CacheError as exc:
                msg = f"corrupt cache entry {key[:12]} ignored ({exc})"
                logger.warning(msg)
                warnings.warn(msg, CacheWarning, stacklevel=2)
                if writable:
                    shutil.rmtree(entry, ignore_errors=True)
                continue
            logger.debug("cache hit %s in %s", key[:12], store)
            return payload
        return None

    def find(self, prefix: str) -> str:
        """The full key starting with ``prefix`` (at least 4 hex digits), in any store."""
        if len(prefix) < 4:
            raise InputError(f"{prefix!r}: give at least 4 characters of a key", field="key")
        hits = sorted({e.key for e in self.list() if e.key.startswith(prefix.lower())})
        if not hits:
            raise InputError(f"{prefix!r}: no cache entry with this key (see `linkfea cache list`)",
                             field="key")
        if len(hits) > 1:
            raise InputError(f"{prefix!r}: ambiguous, matches {', '.join(h[:12] for h in hits)}",
                             field="key")
        return hits[0]

    # -- writing ----------------------------------------------------------------------------------
    def put(self, key: str, payload: Mapping[str, Any], *, artifacts: Mapping[str, bytes] | None = None) -> Path:
        """Store ``payload`` (JSON-able; its ``"key"`` is set to ``key``) atomically; return the entry.

        ``artifacts``: extra files of the entry (``name -> bytes``, e.g. ``"surface.npz"``), written in
        the same temporary folder and moved into place with the payload; their sha256 digests are
        recorded in ``payload["artifacts"]`` and so covered by the payload's checksum
        (read back by :meth:`artifact`).
        """
        if not _is_key(key):
            raise CacheError(f"{key!r} is not a sha256 hex key")
        payload = dict(payload)
        payload["key"] = key
        artifacts = dict(artifacts or {})
        for name in artifacts:
            if name in (_PAYLOAD, _DIGEST) or "/" in name or name.startswith("."):
                raise CacheError(f"{name!r}: not a valid artifact name")
        if artifacts:
            payload["artifacts"] = {n: {"sha256": hashlib.sha256(b).hexdigest(), "bytes": len(b)}
                                    for n, b in sorted(artifacts.items())}
        data = _encode(payload)
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=_TMP_PREFIX, dir=self.root))
        except OSError as exc:
            raise CacheError(f"{self.root}: cannot write the cache ({exc.strerror or exc})") from None
        try:
            for name, blob in (*artifacts.items(), (_PAYLOAD, data), (_DIGEST, hashlib.sha256(data).hexdigest().encode())):
                with open(tmp / name, "wb") as fh:
                    fh.write(blob)
                    fh.flush()
                    os.fsync(fh.fileno())
            _fsync_dir(tmp)
            final = self.root / key
            self._install(tmp, final)
            _fsync_dir(self.root)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        logger.debug("cache put %s", key[:12])
        return final

    def _install(self, tmp: Path, final: Path) -> None:
        try:
            os.replace(tmp, final)
        except OSError:
            if not final.exists():
                raise
            # Another writer got there first, or a corrupt entry sits there.
            try:
                self._read(final)
                shutil.rmtree(tmp, ignore_errors=True)
                return
            except CacheError:
                shutil.rmtree(final, ignore_errors=True)
                os.replace(tmp, final)

    def artifact(self, key: str, name: str) -> bytes | None:
        """The bytes of artifact ``name`` of entry ``key`` (see :meth:`put`), or ``None`` if it has none.

        An artifact whose digest does not match its payload's record makes the entry corrupt: a
        warning, the user-store entry removed (recomputed next time), ``None``.
        """
        for store, writable in self._stores():
            entry = store / key
            if not entry.is_dir():
                continue
            try:
                rec = (self._read(entry).get("artifacts") or {}).get(name)
                if rec is None:
                    return None
                try:
                    blob = (entry / name).read_bytes()
                except OSError as exc:
                    raise CacheError(f"{entry}: artifact {name} missing ({exc.strerror or exc})") from None
                if hashlib.sha256(blob).hexdigest() != rec.get("sha256"):
                    raise CacheError(f"{entry}: artifact {name}: checksum mismatch")
                return blob
            except CacheError as exc:
                msg = f"corrupt cache entry {key[:12]} ignored ({exc})"
                logger.warning(msg)
                warnings.warn(msg, CacheWarning, stacklevel=2)
                if writable:
                    shutil.rmtree(entry, ignore_errors=True)
        return None

    def get_or_compute(self, key: str, fn: Callable[[], Mapping[str, Any]], *, refresh: bool = False,
                       artifacts: Callable[[], Mapping[str, bytes]] | None = None) -> tuple[dict[str, Any], bool]:
        """``(payload, hit)``: the stored payload, or ``fn()`` stored then returned.

        ``refresh``: compute even when an entry exists (then stored like any result: :meth:`put`
        keeps an existing valid entry).  ``artifacts``: called after ``fn`` for the entry's extra
        files (see :meth:`put`).  If ``fn`` raises, nothing is
        stored; if the store cannot be written, a :class:`CacheWarning` says so and the computed
        payload is returned.
        """
        got = None if refresh else self.get(key)
        if got is not None:
            return got, True
        payload = dict(fn())
        payload["key"] = key
        try:
            self.put(key, payload, artifacts=artifacts() if artifacts is not None else None)
        except CacheError as exc:
            logger.warning("result not cached: %s", exc)
            warnings.warn(f"result not cached: {exc}", CacheWarning, stacklevel=2)
        return payload, False

    # -- maintenance ------------------------------------------------------------------------------
    def _stores(self):
        yield self.root, True
        for b in self.bundled:
            yield b, False

    def list(self) -> list[EntryInfo]:
        """Entries of every store (unreadable ones show as ``<corrupt>``), user store first."""
        out = []
        for store, writable in self._stores():
            if not store.is_dir():
                continue
            for entry in sorted(store.iterdir()):
                if not (entry.is_dir() and _is_key(entry.name)):
                    continue
                label = "user" if writable else f"bundled:{store}"
                size = sum(f.stat().st_size for f in entry.iterdir() if f.is_file())
                try:
                    p = self._read(entry)
                    spec = p.get("spec", {})
                    src = spec.get("source")
                    m = spec.get("mesh", {})
                    mesh = f"P{m.get('order', '?')} {m.get('size', '?'):g} mm" if "size" in m else "?"
                    out.append(EntryInfo(entry.name, label, Path(src).stem if src else spec.get("family", "?"),
                                         spec.get("family", "?"), spec.get("reference", {}).get("model", "?"),
                                         p.get("provenance", {}).get("date", "?"), size, mesh))
                except CacheError:
                    out.append(EntryInfo(entry.name, label, "<corrupt>", "?", "?", "?", size))
        return out

    def _remove_temps(self, older_than: float) -> list[str]:
        gone = []
        if not self.root.is_dir():
            return gone
        now = time.time()
        for entry in self.root.iterdir():
            if entry.name.startswith(_TMP_PREFIX) and now - entry.stat().st_mtime >= older_than:
                shutil.rmtree(entry, ignore_errors=True)
                gone.append(entry.name)
        return gone

    def verify(self, *, stale_seconds: float = STALE_SECONDS) -> VerifyReport:
        """Check every entry's checksum in every store; remove corrupt user entries and stale temp dirs."""
        ok, bad = [], []
        for store, writable in self._stores():
            if not store.is_dir():
                continue
            label = "user" if writable else f"bundled:{store}"
            for entry in sorted(store.iterdir()):
                if not (entry.is_dir() and _is_key(entry.name)):
                    continue
                try:
                    for name in self._read(entry).get("artifacts") or {}:
                        if self.artifact(entry.name, name) is None:  # pragma: no cover - artifact() removed it
                            raise CacheError(f"{entry}: artifact {name} corrupt")
                    ok.append((entry.name, label))
                except CacheError as exc:
                    bad.append((entry.name, label, str(exc)))
                    if writable:
                        shutil.rmtree(entry, ignore_errors=True)
        return VerifyReport(tuple(ok), tuple(bad), tuple(self._remove_temps(stale_seconds)))

    def clear(self) -> int:
        """Remove every entry (and temp dir) of the user store; return the number of entries removed."""
        n = 0
        if not self.root.is_dir():
            return 0
        for entry in self.root.iterdir():
            if entry.is_dir() and (_is_key(entry.name) or entry.name.startswith(_TMP_PREFIX)):
                n += _is_key(entry.name)
                shutil.rmtree(entry, ignore_errors=True)
        return n

    def export(self, key: str, dest: str | os.PathLike) -> Path:
        """Copy the (verified) entry ``key`` into the store at ``dest``, e.g. the bundled
        ``<data>/compliance`` folder; return the new entry's path."""
        payload = self.get(key)
        if payload is None:
            raise CacheError(f"no valid cache entry {key[:12]} in {self.root} to export")
        arts = {n: self.artifact(key, n) for n in payload.pop("artifacts", None) or {}}
        return Cache(dest, bundled=()).put(key, payload, artifacts={n: b for n, b in arts.items() if b is not None})


def default_cache(root: str | os.PathLike | None = None) -> Cache:
    """The cache at ``root``, else ``$LINKFEA_CACHE``, else the per-user default (:mod:`linkfea.paths`)."""
    return Cache(cache_dir(root))


def is_key_prefix(s: str) -> bool:
    """Whether ``s`` could be a key or a prefix of one (4 to 64 hex digits)."""
    return 4 <= len(s) <= 64 and all(c in "0123456789abcdef" for c in s.lower())
