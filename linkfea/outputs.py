"""Output folders that linkfea owns: refused unless they are linkfea's, replaced atomically, locked.

The rules (README "Outputs"):

Ownership
    Every report folder linkfea writes (``linkfea run --out``, ``linkfea sweep --out``) holds a
    marker file :data:`MARKER` (``.linkfea-report``: JSON ``{"kind", "version", "date"}``).  An
    existing output path is accepted only if it is missing, an empty folder, or a folder whose
    marker names the same kind; a file, a non-empty folder without the marker (a stranger's
    folder, ``--out .``, ``--out docs``), the current folder or one of its parents are refused
    with one :class:`~linkfea.errors.InputError` line (exit 2) before any computation.
Atomic replacement
    The new report is built completely in a hidden sibling ``.<name>.tmp-*`` and only then
    swapped with the old one by ``renameat2(RENAME_EXCHANGE)`` (Linux ≥ 3.15; one atomic system
    call, so the path always names a complete report, old or new, whenever the process is
    killed); the old report, now in the sibling, is then removed.  Where the filesystem does not
    support the exchange (``EINVAL``/``ENOSYS``/``ENOTSUP``), two renames are used: old →
    ``.<name>.old-*``, new → path; a kill between them leaves the old report in the ``.old-*``
    sibling, which the next run into the same path restores before anything else (recovery).
    Siblings ``.<name>.tmp-*`` / ``.<name>.old-*`` left by a killed run are removed by the next
    run (under the lock, so never a live writer's).  A symlink swap was rejected: it would turn
    the user's folder into a symlink, and ``rm -r out/x`` or a copy would then act on the link.
Lock
    ``fcntl.flock`` on ``.<name>.lock`` beside the folder, taken before any computation and held
    until the report is in place: a second concurrent run into the same folder fails at once with
    one line naming the lock.  The holder removes the lock file before unlocking; a run that
    locked a file since removed retries on the new one, so two runs never both hold it.  A killed
    run's lock file stays (empty, harmless): the kernel released its lock.
Names
    :func:`check_file_name`: a study's or sweep's ``name`` is a file name, never a path.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import fcntl
import json
import logging
import os
import re
import shutil
import tempfile
import time
from datetime import datetime, timezone
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Callable

from .errors import InputError

logger = logging.getLogger(__name__)

#: The marker file of a linkfea output folder.
MARKER = ".linkfea-report"
#: Kinds of output folder.
KINDS = ("study", "sweep")
#: A study's or sweep's name: a file name of letters, digits, ``_.-`` not starting with ``.``.
NAME_RE = re.compile(r"^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,127}$")

#: Test hook: ``LINKFEA_TEST_SWAP_PAUSE=<step>:<seconds>`` sleeps at that step of :meth:`OutputFolder.publish`
#: (steps: ``built``, ``exchanged``, ``moved-old``, ``installed``) so that a test can kill the writer there.
_PAUSE_ENV = "LINKFEA_TEST_SWAP_PAUSE"


def pause_for_test(env: str, step: str) -> None:
    """The test hook of a multi-step write: with ``$env = "<step>:<seconds>"`` print that the writer has
    reached ``step`` and sleep there, so that a test can kill or race it (unset: nothing)."""
    spec = os.environ.get(env)
    if spec and spec.split(":")[0] == step:
        print(f"linkfea-test-step {step}", flush=True)
        time.sleep(float(spec.split(":")[1]))


def _pause(step: str) -> None:
    pause_for_test(_PAUSE_ENV, step)


def check_file_name(name, *, source=None, field: str = "name") -> str:
    """``name`` if it is a usable file name (:data:`NAME_RE`), else a one-line :class:`InputError`."""
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise InputError(f"{name!r}: must be a file name (1 to 128 letters, digits, '_', '.', '-', "
                         "not starting with '.'; never a path)", source=source, field=field)
    return name


def _version() -> str | None:
    try:
        return version("linkfea")
    except PackageNotFoundError:  # pragma: no cover
        return None


def marker_of(folder: Path) -> dict | None:
    """The parsed marker of ``folder``, or ``None`` if it has none (or an unreadable one)."""
    try:
        doc = json.loads((folder / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def write_marker(folder: Path, kind: str) -> None:
    """Write the marker of a ``kind`` output into ``folder``."""
    doc = {"kind": kind, "version": _version(),
           "date": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    (folder / MARKER).write_text(json.dumps(doc) + "\n", encoding="utf-8")


def check_output(path: str | os.PathLike, kind: str, *, field: str = "--out") -> Path:
    """The absolute output folder ``path`` if linkfea may (re)place a ``kind`` report there.

    Raises
    ------
    InputError
        ``path`` is a file, the current folder or one of its parents, or an existing non-empty
        folder without a ``kind`` marker (nothing is touched).
    """
    p = Path(path)
    out = Path(os.path.abspath(p))
    if out.is_symlink():
        raise InputError(f"{str(p)!r}: is a symbolic link; give the folder itself", field=field)
    out = out.resolve()
    cwd = Path.cwd().resolve()
    if out == cwd or out in cwd.parents:
        raise InputError(f"{str(p)!r}: is the current folder or contains it; give a new or a linkfea "
                         "report folder", field=field)
    if out.exists() and not out.is_dir():
        raise InputError(f"{str(p)!r}: exists and is not a folder; give a new or a linkfea report folder",
                         field=field)
    if out.is_dir():
        try:
            names = os.listdir(out)
        except OSError as exc:
            raise InputError(f"{str(p)!r}: cannot be read ({exc.strerror})", field=field) from None
        if names:
            m = marker_of(out)
            if m is None:
                raise InputError(f"{str(p)!r}: a non-empty folder that is not a linkfea report (no {MARKER} "
                                 "marker; reports of linkfea before the marker have none either): give a new "
                                 "folder, or remove this one yourself", field=field)
            if m.get("kind") != kind:
                raise InputError(f"{str(p)!r}: a linkfea {m.get('kind')} output, not a {kind} report; "
                                 "give another folder", field=field)
    return out


def _renameat2_exchange():
    """``fn(a, b)`` exchanging two paths atomically, or ``None`` where libc has no renameat2."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):  # pragma: no cover - not glibc >= 2.28
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    AT_FDCWD, RENAME_EXCHANGE = -100, 2

    def exchange(a: Path, b: Path) -> None:
        if fn(AT_FDCWD, os.fsencode(a), AT_FDCWD, os.fsencode(b), RENAME_EXCHANGE) != 0:
            e = ctypes.get_errno()
            raise OSError(e, os.strerror(e), str(a), None, str(b))

    return exchange


_EXCHANGE = _renameat2_exchange()


class OutputFolder:
    """An output folder being (re)written: checked, locked, recovered, then replaced atomically.

    Use as a context manager around the whole run (the check and the lock come before any
    computation), then :meth:`publish` the finished report::

        with OutputFolder(out, "study") as target:
            ...compute...
            target.publish(lambda tmp: write_files(tmp))
    """

    def __init__(self, path: str | os.PathLike, kind: str, *, field: str = "--out"):
        if kind not in KINDS:
            raise ValueError(kind)
        self.given = Path(path)
        self.kind = kind
        self.field = field
        self.path = check_output(path, kind, field=field)
        self._lock_fd: int | None = None

    @property
    def lock_path(self) -> Path:
        return self.path.parent / f".{self.path.name}.lock"

    def __enter__(self) -> "OutputFolder":
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"{str(self.given)!r}: cannot create its parent folder ({exc.strerror})",
                             field=self.field) from None
        while True:
            try:
                fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o666)
            except OSError as exc:
                raise InputError(f"{str(self.given)!r}: cannot create the folder's lock {self.lock_path} "
                                 f"({exc.strerror})", field=self.field) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise InputError(f"{str(self.given)!r}: another linkfea run is writing this folder "
                                 f"(lock {self.lock_path}); wait for it or choose another --out",
                                 field=self.field) from None
            try:  # the lock file may have been removed by its previous holder meanwhile: lock the new one
                same = os.path.samestat(os.fstat(fd), os.stat(self.lock_path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        self._lock_fd = fd
        try:
            self._recover()
            self.path = check_output(self.given, self.kind, field=self.field)  # as it is now, under the lock
        except BaseException:
            self._unlock()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self._unlock()

    def _unlock(self) -> None:
        """Remove the lock file (while still holding it: a waiter then retries on a fresh file) and unlock."""
        if self._lock_fd is not None:
            try:
                os.unlink(self.lock_path)
            except OSError:
                pass
            fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
            os.close(self._lock_fd)
            self._lock_fd = None

    def _siblings(self, tag: str) -> list[Path]:
        prefix = f".{self.path.name}.{tag}-"
        return sorted(p for p in self.path.parent.iterdir() if p.name.startswith(prefix) and p.is_dir())

    def _recover(self) -> None:
        """Restore a report a killed run left in ``.<name>.old-*``; remove killed runs' siblings."""
        olds = self._siblings("old")
        if not self.path.exists():
            for old in reversed(olds):  # the newest complete old report
                if (marker_of(old) or {}).get("kind") == self.kind:
                    os.rename(old, self.path)
                    logger.warning("restored the report %s left by an interrupted run", self.path)
                    olds.remove(old)
                    break
        for p in olds + self._siblings("tmp"):
            shutil.rmtree(p, ignore_errors=True)

    def publish(self, build: Callable[[Path], None]) -> Path:
        """Build the report with ``build(tmp_folder)``, mark it, and put it at :attr:`path` atomically.

        On any error the temporary folder is removed and the previous report is left as it was.
        """
        if self._lock_fd is None:
            raise RuntimeError("OutputFolder.publish outside its with-block")
        out = self.path
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
        try:
            os.chmod(tmp, 0o777 & ~umask())
            build(tmp)
            write_marker(tmp, self.kind)
            _pause("built")
            if out.exists():
                self._replace(tmp, out)
            else:
                os.rename(tmp, out)
                _pause("installed")
        finally:
            shutil.rmtree(tmp, ignore_errors=True)  # the old report after a swap, or a failed build
        return out

    def _replace(self, tmp: Path, out: Path) -> None:
        if _EXCHANGE is not None and not os.environ.get("LINKFEA_TEST_NO_EXCHANGE"):
            try:
                _EXCHANGE(tmp, out)  # out: the new report; tmp: the old one, removed by publish()
                _pause("exchanged")
                return
            except OSError as exc:
                if exc.errno not in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
                    raise
                logger.debug("renameat2(RENAME_EXCHANGE) unsupported here (%s): two renames", exc)
        old = out.parent / f".{out.name}.old-{os.getpid()}-{time.time_ns()}"
        os.rename(out, old)
        _pause("moved-old")
        try:
            os.rename(tmp, out)
        except BaseException:
            os.rename(old, out)
            raise
        _pause("installed")
        shutil.rmtree(old, ignore_errors=True)


def umask() -> int:
    """The process's umask (read from ``/proc/self/status`` where possible: setting and restoring it
    is not thread-safe)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):  # pragma: no cover - not Linux
        pass
    u = os.umask(0o022)  # pragma: no cover
    os.umask(u)  # pragma: no cover
    return u  # pragma: no cover
