"""Input files are regular files of bounded size (issue 21).

A FIFO named ``.vtu`` blocks the first read forever, ``/dev/urandom`` named ``.stl`` grows
memory without bound: :func:`check_input_file` refuses both before the file is opened (a path
that is not a regular file, a file larger than :data:`MAX_BYTES` for its kind), with one line
that names the path, what it is, the size and the limit.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np

from .errors import MeshError, count_of

#: the largest input file of each kind (bytes): a 10M-triangle binary STL is 0.5 GB
MAX_BYTES = {"mesh": 8 * 2**30, "surface": 2 * 2**30, "curve": 256 * 2**20}

_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


def _gib(n: float) -> str:
    for unit, size in (("GB", 2**30), ("MB", 2**20), ("KB", 2**10)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{int(n)} bytes"


def check_input_file(path: str | Path, kind: str) -> int:
    """Raise :class:`MeshError` unless ``path`` is a regular file (after symlinks) of at most
    ``MAX_BYTES[kind]`` bytes; return its size. Nothing is opened."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise MeshError(f"{kind} file not found: {path}") from None
    except OSError as exc:
        raise MeshError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        what = next((name for test, name in _KINDS if test(st.st_mode)), "not a regular file")
        raise MeshError(f"{path} is {what}, not a {kind} file; give the path of a regular file")
    limit = MAX_BYTES[kind]
    if st.st_size > limit:
        raise MeshError(f"{path}: the {kind} file is {_gib(st.st_size)}, larger than the limit "
                        f"of {_gib(limit)} for {kind} files")
    return int(st.st_size)


def check_finite(path: str | Path, points: np.ndarray, what: str = "vertex") -> None:
    """Raise :class:`MeshError` naming the first ``what`` of ``points`` (n,3) whose coordinates
    are not all finite (NaN, inf, or a number too large for a double)."""
    P = np.asarray(points, dtype=np.float64).reshape(len(points), -1)
    bad = ~np.isfinite(P).all(axis=1)
    if bad.any():
        i, n = int(np.flatnonzero(bad)[0]), int(bad.sum())
        raise MeshError(f"{path}: {count_of(n, f'{what} has', f'{what}s have')} a coordinate "
                        f"that is not a finite number (the first: {what} {i + 1}, "
                        f"{P[i].tolist()}); every coordinate must be finite")
