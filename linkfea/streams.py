"""Keep stdout for the requested result: C libraries' output goes to the log.

OpenCASCADE's STEP reader and gmsh's HXT mesher print to the process's file descriptor 1 from C
and C++ code (``PLC Error: ...``, ``*** Step reader ...``), bypassing Python's ``sys.stdout``; with
``linkfea link --json -`` that output would corrupt the JSON.  :func:`c_stdout_to_log` points file
descriptor 1 at an anonymous temporary file for the duration of a gmsh session
(:func:`linkfea.mesh.gmsh_session`) and forwards what was written there, line by line, to the
``linkfea.gmsh`` logger at INFO level (``-v`` shows it).  A file rather than a pipe: a pipe has a
bounded buffer, and a C writer blocked on a full pipe that nobody reads in the same thread would
hang the process.  Python's own ``sys.stdout`` is flushed before and kept meanwhile (the result
is printed after the session).  The redirection is process-wide (file descriptors are), re-entrant
and serialised by a lock.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import logging
import os
import sys
import tempfile
import threading
from typing import Iterator

log = logging.getLogger("linkfea.gmsh")

_lock = threading.RLock()
_depth = 0

try:
    _libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
except OSError:  # pragma: no cover - no C library to flush
    _libc = None


def _flush_c_stdio() -> None:
    """``fflush(NULL)``: C's stdout buffer (and C++'s ``std::cout``, synced with it) to fd 1 now."""
    if _libc is not None:
        _libc.fflush(None)


@contextlib.contextmanager
def c_stdout_to_log(label: str = "gmsh") -> Iterator[None]:
    """Redirect file descriptor 1 to a temporary file inside the block; forward its lines to the log."""
    global _depth
    with _lock:
        if _depth:  # already redirected by an outer block
            _depth += 1
            try:
                yield
            finally:
                _depth -= 1
            return
        try:
            sys.stdout.flush()
        except (AttributeError, ValueError, OSError):  # pragma: no cover - a closed or odd sys.stdout
            pass
        try:
            saved = os.dup(1)
        except OSError:  # pragma: no cover - no fd 1 at all: nothing to protect
            yield
            return
        sink = tempfile.TemporaryFile()
        os.dup2(sink.fileno(), 1)
        _depth = 1
        try:
            yield
        finally:
            _depth = 0
            _flush_c_stdio()
            os.dup2(saved, 1)
            os.close(saved)
            sink.seek(0)
            text = sink.read().decode("utf-8", "replace")
            sink.close()
            for line in text.splitlines():
                if line.strip():
                    log.info("%s: %s", label, line.rstrip())
