"""Triangle surface files: binary little-endian PLY (float64 vertices, int32 faces) and OBJ;
and curve files (nodal lines): OBJ ``l`` lines, one per polyline, and PLY ``edge`` elements.

Vertices are written as given (model coordinates) and exactly: PLY ``double`` properties, OBJ
17 significant digits (a float32 file would move a boundary vertex off ∂M by 1e-7 of the size
and change areas); faces are 0-based in PLY, 1-based in OBJ.
Writes are atomic (:func:`..atomic.atomic_path`). A closed polyline repeats its first vertex at
the end of its OBJ ``l`` line, and gets a closing edge in PLY.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_path

__all__ = ["read_curves", "read_surface", "write_curves", "write_obj", "write_ply",
           "write_surface"]

_FACE = np.dtype([("n", "u1"), ("v", "<i4", (3,))])
#: the vertex properties of the PLY files written here (float64, exact)
_XYZ = "property double x\nproperty double y\nproperty double z\n"


def _check(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    V = np.asarray(V, dtype=np.float64).reshape(-1, 3)
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    if F.size and (F.min() < 0 or F.max() >= len(V)):
        raise ValueError("face index out of range")
    if F.size and F.max() >= 2**31:
        raise ValueError("too many vertices for int32 face indices")
    return V, F


def write_ply(path: str | Path, V: np.ndarray, F: np.ndarray) -> Path:
    """Write a binary little-endian PLY: float64 x,y,z and `list uchar int vertex_indices`."""
    V, F = _check(V, F)
    path = Path(path)
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment flatbundle zero surface\n"
        f"element vertex {len(V)}\n{_XYZ}"
        f"element face {len(F)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    faces = np.empty(len(F), dtype=_FACE)
    faces["n"] = 3
    faces["v"] = F
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(header.encode("ascii"))
        fh.write(V.astype("<f8").tobytes())
        fh.write(faces.tobytes())
    return path


def write_obj(path: str | Path, V: np.ndarray, F: np.ndarray) -> Path:
    """Write a Wavefront OBJ (``v x y z`` lines, then ``f a b c`` with 1-based indices)."""
    V, F = _check(V, F)
    path = Path(path)
    buf = io.StringIO()
    buf.write("# flatbundle zero surface\n")
    if len(V):
        np.savetxt(buf, V, fmt="v %.17g %.17g %.17g")
    if len(F):
        np.savetxt(buf, F + 1, fmt="f %d %d %d")
    with atomic_path(path) as tmp:
        tmp.write_text(buf.getvalue())
    return path


def write_surface(path: str | Path, surface: Any) -> Path:
    """Write ``surface.vertices`` / ``surface.triangles`` as .ply or .obj (by suffix)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".ply":
        return write_ply(path, surface.vertices, surface.triangles)
    if suffix == ".obj":
        return write_obj(path, surface.vertices, surface.triangles)
    raise ValueError(f"unsupported surface format {path.suffix!r}: use .ply or .obj")


def _vertex_dtype(header: list[str]) -> np.dtype:
    """The x, y, z property type of a PLY written here: double (now) or float (older files)."""
    return np.dtype("<f8" if "property double x" in header else "<f4")


def read_surface(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read back a triangle surface written by :func:`write_ply` or :func:`write_obj`."""
    path = Path(path)
    if path.suffix.lower() == ".obj":
        V, F = [], []
        for line in path.read_text().splitlines():
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "v":
                V.append([float(x) for x in parts[1:4]])
            elif parts[0] == "f":
                F.append([int(x.split("/")[0]) - 1 for x in parts[1:4]])
        return np.array(V, dtype=np.float64).reshape(-1, 3), np.array(F, np.int64).reshape(-1, 3)
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    if "format binary_little_endian 1.0" not in header:
        raise ValueError(f"{path}: only binary little-endian PLY is supported")
    counts = {ln.split()[1]: int(ln.split()[2]) for ln in header if ln.startswith("element")}
    nv, nf = counts.get("vertex", 0), counts.get("face", 0)
    xyz = _vertex_dtype(header)
    V = np.frombuffer(data, dtype=xyz, count=3 * nv, offset=end).reshape(-1, 3)
    faces = np.frombuffer(data, dtype=_FACE, count=nf, offset=end + 3 * xyz.itemsize * nv)
    if nf and (faces["n"] != 3).any():
        raise ValueError(f"{path}: only triangle faces are supported")
    return V.astype(np.float64), faces["v"].astype(np.int64)


# ---------------------------------------------------------------------- curves
_EDGE = np.dtype([("a", "<i4"), ("b", "<i4")])


def _polyline_edges(pieces: list[np.ndarray], closed: np.ndarray) -> np.ndarray:
    """(e,2) vertex pairs of polylines (a closing pair for closed ones)."""
    out = [np.stack([p[:-1], p[1:]], 1) for p in pieces if len(p) > 1]
    out += [np.array([[p[-1], p[0]]]) for p, c in zip(pieces, closed, strict=True)
            if c and len(p) > 2]
    return np.concatenate(out).astype(np.int64) if out else np.zeros((0, 2), dtype=np.int64)


def write_curves(path: str | Path, vertices: np.ndarray, pieces: list[np.ndarray],
                 closed: np.ndarray | list[bool]) -> Path:
    """Write polylines (index arrays into ``vertices``; ``closed`` per polyline) as .obj ``l``
    lines or .ply edges (by suffix)."""
    path = Path(path)
    V = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    closed = np.asarray(closed, dtype=bool).reshape(-1)
    pieces = [np.asarray(p, dtype=np.int64) for p in pieces]
    if any(p.size and (p.min() < 0 or p.max() >= len(V)) for p in pieces):
        raise ValueError("curve vertex index out of range")
    suffix = path.suffix.lower()
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".obj":
        buf = io.StringIO()
        buf.write("# flatbundle nodal curves\n")
        if len(V):
            np.savetxt(buf, V, fmt="v %.17g %.17g %.17g")
        for p, c in zip(pieces, closed, strict=True):
            idx = np.append(p, p[0]) if c else p
            buf.write("l " + " ".join(str(int(i) + 1) for i in idx) + "\n")
        with atomic_path(path) as tmp:
            tmp.write_text(buf.getvalue())
        return path
    if suffix == ".ply":
        E = _polyline_edges(pieces, closed)
        header = (
            "ply\nformat binary_little_endian 1.0\ncomment flatbundle nodal curves\n"
            f"element vertex {len(V)}\n{_XYZ}"
            f"element edge {len(E)}\nproperty int vertex1\nproperty int vertex2\nend_header\n"
        )
        edges = np.empty(len(E), dtype=_EDGE)
        edges["a"], edges["b"] = E[:, 0], E[:, 1]
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            fh.write(header.encode("ascii"))
            fh.write(V.astype("<f8").tobytes())
            fh.write(edges.tobytes())
        return path
    raise ValueError(f"unsupported curve format {path.suffix!r}: use .obj or .ply")


def read_curves(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read back ``(vertices (n,3), edges (e,2))`` of a curve file from :func:`write_curves`."""
    path = Path(path)
    if path.suffix.lower() == ".obj":
        V, E = [], []
        for line in path.read_text().splitlines():
            parts = line.split()
            if parts and parts[0] == "v":
                V.append([float(x) for x in parts[1:4]])
            elif parts and parts[0] == "l":
                idx = [int(x) - 1 for x in parts[1:]]
                E += list(zip(idx[:-1], idx[1:], strict=True))
        return np.array(V, dtype=np.float64).reshape(-1, 3), np.array(E, np.int64).reshape(-1, 2)
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    counts = {ln.split()[1]: int(ln.split()[2]) for ln in header if ln.startswith("element")}
    nv, ne = counts.get("vertex", 0), counts.get("edge", 0)
    xyz = _vertex_dtype(header)
    V = np.frombuffer(data, dtype=xyz, count=3 * nv, offset=end).reshape(-1, 3)
    E = np.frombuffer(data, dtype=_EDGE, count=ne, offset=end + 3 * xyz.itemsize * nv)
    return V.astype(np.float64), np.stack([E["a"], E["b"]], 1).astype(np.int64)
