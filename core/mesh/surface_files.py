"""User surface files in: ``.obj``, ``.stl`` (ASCII or binary), ``.ply`` (ASCII or binary,
either endianness) and ``.off``; polygons are fan-triangulated.

:func:`read_surface_file` returns ``(V (n,3) float64, F (k,3) int64)``; STL triangles carry no
shared vertices, so coincident corners are merged (exactly equal coordinates). Bad files raise
:class:`.errors.MeshError` with one line naming the file and what is wrong.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from .inputs import check_finite, check_input_file
from .tetmesh import MeshError

__all__ = ["SURFACE_SUFFIXES", "read_surface_file"]

SURFACE_SUFFIXES = (".obj", ".stl", ".ply", ".off")


def _fan(polys: list[np.ndarray]) -> np.ndarray:
    """Triangles of polygons (index arrays), fanned from each polygon's first vertex, in the
    polygons' order."""
    if not polys:
        return np.zeros((0, 3), dtype=np.int64)
    sizes = np.array([len(p) for p in polys])
    if (sizes < 3).any():
        raise ValueError("a face has fewer than 3 vertices")
    start = np.concatenate([[0], np.cumsum(sizes - 2)])
    out = np.empty((start[-1], 3), dtype=np.int64)
    for n in np.unique(sizes):  # one vectorized fan per polygon size, in the file's order
        which = np.flatnonzero(sizes == n)
        P = np.array([polys[i] for i in which], dtype=np.int64)
        k = np.arange(1, n - 1)
        rows = (start[which][:, None] + np.arange(n - 2)).ravel()
        out[rows] = np.stack([np.repeat(P[:, :1], n - 2, 1), P[:, k], P[:, k + 1]],
                             2).reshape(-1, 3)
    return out


def _read_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    V, polys = [], []
    for line in path.read_text(errors="replace").splitlines():
        if line.startswith("v "):
            V.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            idx = np.array([int(x.split("/")[0]) for x in line.split()[1:]], dtype=np.int64)
            polys.append(np.where(idx < 0, idx + len(V), idx - 1))
    return np.array(V, float).reshape(-1, 3), _fan(polys)


def _merge(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Triangle soup (k,3,3) -> shared vertices."""
    V, inv = np.unique(T.reshape(-1, 3), axis=0, return_inverse=True)
    return V, inv.reshape(-1, 3).astype(np.int64)


#: the bytes an ASCII STL is made of (printable ASCII and whitespace)
_TEXT_BYTES = bytes(range(32, 127)) + b"\t\n\r\x0b\x0c"


def _read_stl(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Binary when the size is 84 + 50 n (n: the count at byte 80); ASCII when every byte is
    text and it starts with "solid"; a binary file of another size (whatever its 80-byte
    header says, often "solid ...") is truncated or damaged."""
    data = path.read_bytes()
    n = int(np.frombuffer(data, "<u4", 1, 80)[0]) if len(data) >= 84 else None
    if n is not None and len(data) == 84 + 50 * n:
        rec = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
        return _merge(np.frombuffer(data, rec, n, 84)["v"].astype(np.float64))
    if data.translate(None, _TEXT_BYTES):  # not text: a binary STL of the wrong size
        size = f"{84 + 50 * n} bytes for its {n} triangles" if n is not None else "84 bytes"
        raise ValueError(f"a binary STL that is truncated or damaged: it has {len(data)} bytes, "
                         f"its header calls for {size}")
    text = data.decode("ascii")
    if not text.lstrip().startswith("solid"):
        raise ValueError("neither binary STL (size does not match its triangle count) nor "
                         "ASCII STL")
    nums = re.findall(r"vertex\s+(\S+)\s+(\S+)\s+(\S+)", text)
    if len(nums) % 3:
        raise ValueError("ASCII STL facet without three vertices")
    return _merge(np.array(nums, dtype=np.float64).reshape(-1, 3, 3))


def _read_off(path: Path) -> tuple[np.ndarray, np.ndarray]:
    lines = [ln.split("#")[0].split() for ln in path.read_text().splitlines()]
    tok = [t for ln in lines for t in ln]
    if not tok or not tok[0].endswith("OFF"):
        raise ValueError("missing OFF header")
    pos = 1
    nv, nf = int(tok[pos]), int(tok[pos + 1])
    pos += 3
    V = np.array(tok[pos:pos + 3 * nv], dtype=np.float64).reshape(nv, 3)
    pos += 3 * nv
    polys = []
    for _ in range(nf):
        n = int(tok[pos])
        polys.append(np.array(tok[pos + 1:pos + 1 + n], dtype=np.int64))
        pos += 1 + n
    return V, _fan(polys)


_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2",
              "int16": "i2", "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4",
              "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4", "double": "f8",
              "float64": "f8"}


def _read_ply(path: Path) -> tuple[np.ndarray, np.ndarray]:
    data = path.read_bytes()
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise ValueError("missing PLY header")
    body = end + len(b"end_header")
    body += 2 if data[body:body + 2] == b"\r\n" else 1
    header = data[:end].decode("ascii", errors="replace").splitlines()
    fmt = next((ln.split()[1] for ln in header if ln.startswith("format")), "")
    elements: list[list] = []  # [name, count, [(prop, type, list-count-type or None)]]
    for ln in header:
        p = ln.split()
        if p and p[0] == "element":
            elements.append([p[1], int(p[2]), []])
        elif p and p[0] == "property" and elements:
            if p[1] == "list":
                elements[-1][2].append((p[4], _PLY_TYPES[p[3]], _PLY_TYPES[p[2]]))
            else:
                elements[-1][2].append((p[2], _PLY_TYPES[p[1]], None))
    if fmt == "ascii":
        rows = iter(data[body:].decode("ascii", errors="replace").split("\n"))
        out: dict = {}
        for name, count, props in elements:
            got = [next(rows).split() for _ in range(count)]
            out[name] = (props, got)
        vp, vr = out.get("vertex", ([], []))
        names = [q[0] for q in vp]
        ix = [names.index(c) for c in "xyz"]
        V = np.array([[float(r[i]) for i in ix] for r in vr], dtype=np.float64).reshape(-1, 3)
        fp, fr = out.get("face", ([], []))
        lst = next(i for i, q in enumerate(fp) if q[2] is not None) if fp else 0
        polys = [np.array(r[lst + 1:lst + 1 + int(r[lst])], dtype=np.int64) for r in fr]
        return V, _fan(polys)
    order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(fmt)
    if order is None:
        raise ValueError(f"unknown PLY format {fmt!r}")
    pos, V, F = body, None, None
    for name, count, props in elements:
        if all(q[2] is None for q in props):
            dt = np.dtype([(q[0], order + q[1]) for q in props])
            arr = np.frombuffer(data, dt, count, pos)
            pos += dt.itemsize * count
            if name == "vertex":
                V = np.stack([arr[c] for c in "xyz"], 1).astype(np.float64)
            continue
        if len(props) == 1 and name == "face":
            cnt_t, idx_t = np.dtype(order + props[0][2]), np.dtype(order + props[0][1])
            n0 = int(np.frombuffer(data, cnt_t, 1, pos)[0])
            dt = np.dtype([("n", cnt_t), ("v", idx_t, (n0,))])
            arr = np.frombuffer(data, dt, count, pos) if len(data) >= pos + dt.itemsize * count \
                else None
            if arr is not None and (arr["n"] == n0).all():
                F = _fan(list(arr["v"].astype(np.int64))) if n0 != 3 else \
                    arr["v"].astype(np.int64)
                pos += dt.itemsize * count
                continue
            polys = []  # mixed polygon sizes: walk the records
            for _ in range(count):
                n = int(np.frombuffer(data, cnt_t, 1, pos)[0])
                polys.append(np.frombuffer(data, idx_t, n, pos + cnt_t.itemsize)
                             .astype(np.int64))
                pos += cnt_t.itemsize + n * idx_t.itemsize
            F = _fan(polys)
            continue
        if name in ("vertex", "face"):
            raise ValueError(f"unsupported PLY {name} properties")
        break  # other list elements after the faces are not needed
    if V is None or F is None:
        raise ValueError("no vertex or face element")
    return V, F


_READERS = {".obj": _read_obj, ".stl": _read_stl, ".ply": _read_ply, ".off": _read_off}


def read_surface_file(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """``(V, F)`` of a triangle or polygon surface file (see the module docstring)."""
    path = Path(path)
    reader = _READERS.get(path.suffix.lower())
    if reader is None:
        raise MeshError(f"{path}: unsupported surface format {path.suffix!r}; use "
                        f"{', '.join(SURFACE_SUFFIXES)}")
    check_input_file(path, "surface")
    try:
        V, F = reader(path)
    except (ValueError, IndexError, StopIteration, KeyError, UnicodeDecodeError) as exc:
        raise MeshError(f"{path}: not a readable {path.suffix[1:].upper()} surface "
                        f"({exc or type(exc).__name__})") from exc
    if len(F) == 0:
        raise MeshError(f"{path}: the file has no faces")
    if F.min() < 0 or F.max() >= len(V):
        raise MeshError(f"{path}: a face refers to a vertex that does not exist")
    check_finite(path, V)
    return V, F


# ---------------------------------------------------------------------- curves in
CURVE_SUFFIXES = (".txt", ".xyz")


def read_polylines(path: str | Path) -> list[np.ndarray]:
    """Closed polylines from a text file: one point ``x y z`` (spaces or commas) per line, a
    blank line (or a line starting with ``#``) between components; a component's last point
    may repeat its first. Each component needs at least 3 distinct points."""
    path = Path(path)
    check_input_file(path, "curve")
    blocks: list[list[list[float]]] = [[]]
    try:
        for line in path.read_text(errors="replace").splitlines():
            parts = line.replace(",", " ").split()
            if not parts or parts[0].startswith("#"):
                if blocks[-1]:
                    blocks.append([])
                continue
            if len(parts) != 3:
                raise ValueError(f"a point needs 3 coordinates, got {line.strip()!r}")
            blocks[-1].append([float(x) for x in parts])
    except ValueError as exc:
        raise MeshError(f"{path}: not a readable polyline file ({exc})") from exc
    curves = [checked_curve(b, k + 1, str(path))
              for k, b in enumerate(b for b in blocks if b)]
    if not curves:
        raise MeshError(f"{path}: the file has no points")
    return curves


def checked_curve(points, k: int, where: str) -> np.ndarray:
    """Component ``k`` (1-based) of a closed curve as an (n,3) array, its last point dropped
    when it repeats the first; the rule: every coordinate finite, at least 3 distinct points.
    :class:`MeshError` naming ``where``, the component and what is wrong."""
    c = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    given = len(c)
    ok = np.isfinite(c).all(axis=1)
    if not ok.all():
        raise MeshError(f"{where}: component {k} has a point with a coordinate that is not a "
                        f"finite number ({c[~ok][0].tolist()}); every coordinate must be one")
    if len(c) > 1 and np.allclose(c[0], c[-1]):
        c = c[:-1]
    distinct = len(np.unique(c, axis=0))
    if distinct < 3:
        raise MeshError(f"{where}: component {k} has {given} points, {distinct} of them "
                        "distinct; a closed curve needs at least 3 distinct points")
    return c
