"""The add-on's persistent child: ``python -m flatbundle.core.app.child --serve WORKDIR``.

One JSON object per line each way (the jobs themselves are :func:`.job.run_job`)::

    stdin   {"id": "r1", "spec": {...}}  (a spec of :mod:`.job`)  |  {"quit": true}
    stdout  {"ready": true, "pid": int}  once, at start
            {"id", "stage", "fraction"}*  then  {"id", "done": true} | {"id", "error": str}
    files   WORKDIR/<id>/result.json and result.npz, atomically, before "done"

Requests run one at a time, in order; a bad request gets its error line and the server keeps
serving. The Pipelines of the last :data:`MAX_SOURCES` sources stay alive (:class:`SourceCache`),
so a request on the same source skips meshing and topology, and on the same class and order
also assembly and factorization. The server exits (code 0) at the end of stdin — the parent
closed the pipe or died —, on ``{"quit": true}``, and, while a request runs, when the parent
dies (:func:`watch_parent`: a watchdog process kills it within a quarter second on every
system, also while fTetWild holds the GIL; on Linux the kernel at once).
"""

from __future__ import annotations

import json
import os
import re
import sys
import threading
import time
from collections import OrderedDict
from pathlib import Path
from typing import TextIO

from ..progress import CancelCheck, Progress
from .job import emit_line, open_pipeline, run_and_write
from .pipeline import Pipeline
from .source_spec import SourceSpec
from .sources import Source
from .watchdog import remove_runner_folder, start_watchdog

#: sources whose Pipelines are kept (each holds a mesh, its topology and factorizations)
MAX_SOURCES = 2

_REQUEST_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")

#: this process's watchdog (:mod:`.watchdog`), kept referenced for the process's life
_WATCHDOG: list = []


class SourceCache:
    """The Pipelines of the last ``size`` sources, least recently used dropped first."""

    def __init__(self, size: int = MAX_SOURCES) -> None:
        self.size = max(1, int(size))
        self._entries: OrderedDict[tuple, tuple[Source, Pipeline]] = OrderedDict()

    def __len__(self) -> int:
        return len(self._entries)

    def open(self, spec: dict, progress: Progress, cancel: CancelCheck
             ) -> tuple[Source, Pipeline, bool]:
        """(source, pipeline, reused) for the spec; a reused pipeline reports to this job's
        ``progress``/``cancel``. Sources are told apart by :meth:`.source_spec.SourceSpec.key`.
        Raises what opening the source raises (nothing is cached)."""
        source = SourceSpec.from_json(spec)
        key = source.key()
        if key in self._entries:
            self._entries.move_to_end(key)
            src, pipe = self._entries[key]
            pipe.progress, pipe.cancel = progress, cancel
            return src, pipe, True
        while len(self._entries) >= self.size:  # free memory before meshing the new one
            self._entries.popitem(last=False)
        src, pipe = open_pipeline(source, progress, cancel)
        self._entries[key] = (src, pipe)
        return src, pipe, False


def _kill_me_with_parent() -> None:
    """Linux: the kernel sends this process SIGKILL when its parent dies — also while a
    mesher holds the GIL, when no Python thread can run. ``FLATBUNDLE_NO_PDEATHSIG=1`` turns
    it off (the tests check that the watchdog alone suffices, as on macOS and Windows)."""
    if not sys.platform.startswith("linux") or os.environ.get("FLATBUNDLE_NO_PDEATHSIG") == "1":
        return
    import ctypes
    import signal

    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PDEATHSIG
    except (OSError, AttributeError):
        pass


def _remove_own_workdir(workdir: Path | None) -> None:
    """Remove the child's working directory if the add-on's runner made it (its name says
    so: ``flatbundle-job-*``, :func:`.watchdog.remove_runner_folder`); a folder a user named is
    never removed."""
    if workdir is not None:
        remove_runner_folder(Path(workdir), wait=0.0)


def watch_parent(interval: float = 0.5, workdir: Path | None = None) -> threading.Thread:
    """End this process when its parent dies, also while a mesher holds the GIL: on every
    system a separate watchdog process (:mod:`.watchdog`: it kills this one and removes the
    runner's ``workdir`` within a quarter second), on Linux also the kernel (PDEATHSIG), and
    a thread that looks every ``interval`` seconds whenever Python runs. The parent is the one
    the runner names (``FLATBUNDLE_PARENT_PID``), else the current one; if it is gone
    already, the process ends here."""
    named = os.environ.get("FLATBUNDLE_PARENT_PID", "")
    parent = int(named) if named.isdigit() else os.getppid()
    _kill_me_with_parent()

    def gone() -> bool:
        return os.getppid() != parent

    if gone():  # died before PDEATHSIG was set
        _remove_own_workdir(workdir)
        os._exit(0)
    _WATCHDOG.append(start_watchdog(parent, workdir))

    def watch() -> None:
        while True:
            time.sleep(interval)
            if gone():
                _remove_own_workdir(workdir)
                os._exit(0)

    thread = threading.Thread(target=watch, name="flatbundle-parent-watch", daemon=True)
    thread.start()
    return thread


def handle(line: str, workdir: Path, cache: SourceCache, stdout: TextIO) -> bool:
    """Serve one request line; return False for ``quit``."""
    try:
        req = json.loads(line)
    except ValueError:
        req = None
    if not isinstance(req, dict):
        emit_line({"id": None, "error": "The request is not a JSON object."}, stdout)
        return True
    if req.get("quit"):
        return False
    rid, spec = req.get("id"), req.get("spec")
    if not isinstance(rid, str) or not _REQUEST_ID.fullmatch(rid):
        emit_line({"id": rid if isinstance(rid, str | int) else None,
               "error": "The request needs an id of letters, digits, '.', '_' or '-'."}, stdout)
        return True
    if not isinstance(spec, dict):
        emit_line({"id": rid, "error": "The request has no job spec."}, stdout)
        return True
    run_and_write(lambda: spec, workdir / rid, lambda obj: emit_line({"id": rid, **obj}, stdout),
                  sources=cache)
    return True


def serve(workdir: Path, stdin: TextIO | None = None, stdout: TextIO | None = None,
          parent_watch: bool = True) -> int:
    """The request loop (see the module docstring); returns the exit code 0."""
    stdin = sys.stdin if stdin is None else stdin
    stdout = sys.stdout if stdout is None else stdout
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    if parent_watch:
        watch_parent(workdir=workdir)
    cache = SourceCache()
    emit_line({"ready": True, "pid": os.getpid()}, stdout)
    while True:
        line = stdin.readline()
        if not line:  # end of stdin: the parent closed the pipe or died
            return 0
        if line.strip() and not handle(line, workdir, cache, stdout):
            return 0
