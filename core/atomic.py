"""Atomic file writes: a temporary file beside the target, then one rename.

Every file the core writes (meshes, surfaces, reports, cache entries, job results) goes
through :func:`atomic_path`, so a killed or failed write never leaves a truncated file, and a
reader sees the old file or the new one, never half of one.
"""

from __future__ import annotations

import contextlib
import os
import re
import time
from collections.abc import Iterator
from pathlib import Path

#: in a folder of our own (the mesh cache), a temporary file of a write older than this
#: (seconds) belongs to a killed process (its pid may have been reused)
ORPHAN_AGE = 600.0
#: the name of :func:`atomic_path`'s temporary files: ``.<stem>.tmp<pid><suffix>``
TEMP_NAME = re.compile(r"^\.(?P<stem>.+)\.tmp(?P<pid>\d+)(?P<suffix>\.[^.]*)?$")


def process_gone(pid: int) -> bool:
    """Whether process ``pid`` has ended (never this process; a process that cannot be checked,
    or another system than POSIX, counts as alive)."""
    if os.name != "posix" or pid == os.getpid() or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:
        return False
    return False


def remove_stale_temps(folder: str | Path, age: float = float("inf"),
                       pattern: re.Pattern = TEMP_NAME) -> list[Path]:
    """Remove the temporary files of killed writes in ``folder``: regular files named like
    ``pattern`` (its group ``pid``) whose process is gone, or older than ``age`` seconds (a
    folder of our own, where a pid may have been reused: the cache's); return them."""
    removed: list[Path] = []
    try:
        candidates = [p for p in Path(folder).iterdir() if pattern.match(p.name)]
    except OSError:
        return removed
    now = time.time()
    for p in candidates:
        try:
            if not p.is_file() or p.is_symlink():
                continue
            pid = int(pattern.match(p.name).group("pid"))
            if process_gone(pid) or (pid != os.getpid() and now - p.stat().st_mtime > age):
                p.unlink()
                removed.append(p)
        except OSError:
            continue
    return removed


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` that is renamed onto it when the block ends
    without an exception (and removed otherwise). The suffix is kept, so writers that pick a
    format from the suffix still work; the name (``.<stem>.tmp<pid><suffix>``) says which
    process wrote it, so the files of killed writes are found: each write first removes
    those of processes that are gone in its folder (:func:`remove_stale_temps`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(path.parent)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def output_problem(path: str | Path, folder: bool = False) -> str | None:
    """Why ``path`` cannot be written (as a file, or with ``folder`` as a folder to write
    into), or None: checked before any work, so a long run never fails at its last step."""
    path = Path(path)
    if folder and path.exists() and not path.is_dir():
        return f"{path} is a file, not a folder"
    if not folder and path.is_dir():
        return f"{path} is a folder, not a file"
    anc = path if folder else path.parent
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if anc.exists() and not anc.is_dir():
        return f"{anc} is a file, so {path} cannot be made"
    if not os.access(anc, os.W_OK | os.X_OK):
        return f"cannot write into {anc} (no permission)"
    return None
