"""Reading and writing tetrahedral meshes.

``.npz`` is the lossless format (``points``, ``tets``, optional ``corner_coords`` and the metric
spec ``metric`` / ``metric_params``): it keeps glued manifolds and their metric. Every other
volume format goes through meshio (``.vtu``, ``.msh``, ``.mesh``, ...) and holds embedded meshes
only. Reading validates the mesh (:meth:`.TetMesh.from_arrays`), except an ``.npz`` written by
:func:`save_mesh` from a validated mesh: it carries ``validated_checksum``, a BLAKE2b digest of
its arrays, and loads without re-validation when the arrays still match it. (A guard against
damaged or edited files, not against forgery: a forged file can only make a run fail.)
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import zipfile
import zlib
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from .inputs import check_input_file
from .tetmesh import MeshError, TetMesh

__all__ = ["load_mesh", "load_named_mesh", "save_mesh"]


NPZ_CONTENT = ("a NumPy archive (numpy.savez) with arrays 'points' (n,3) and 'tets' (m,4), "
               "optionally 'corner_coords' (m,4,3), 'metric' and 'metric_params'")


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    """The arrays of an .npz mesh file, fully read; :class:`MeshError` for a file that is not
    such an archive (truncated, empty, garbage, a pickle, an .npy) or lacks the arrays."""
    try:  # our own handle: np.load leaks its file when the zip directory is damaged
        with open(path, "rb") as fh:
            z = np.load(fh, allow_pickle=False)
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise MeshError(f"{path}: this is a single NumPy array, not {NPZ_CONTENT}")
            with z:
                missing = [k for k in ("points", "tets") if k not in z.files]
                if missing:
                    raise MeshError(f"{path}: no {' or '.join(map(repr, missing))} array in "
                                    f"it; an .npz mesh is {NPZ_CONTENT}")
                return {k: z[k] for k in z.files}
    except MeshError:
        raise
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, KeyError) as exc:
        if path.stat().st_size == 0:
            what = "the file is empty"
        elif isinstance(exc, ValueError) and "pickle" in str(exc):
            what = "it is not a NumPy archive"
        else:
            what = f"it is truncated or damaged: {_first_line(exc)}"
        raise MeshError(f"{path}: cannot read this .npz file ({what}); an .npz mesh is "
                        f"{NPZ_CONTENT}") from exc


CHECKSUM_KEY = "validated_checksum"
_CHECKSUM_TAG = b"flatbundle validated TetMesh v1"


def mesh_checksum(points: np.ndarray, tets: np.ndarray, corner_coords: np.ndarray | None,
                  metric_name: str, metric_params: np.ndarray) -> str:
    """Hex BLAKE2b digest of a mesh's arrays (dtype, shape and bytes) and metric spec."""
    h = hashlib.blake2b(_CHECKSUM_TAG, digest_size=20)
    arrays = [np.asarray(points), np.asarray(tets),
              np.asarray(metric_params, dtype=np.float64).ravel()]
    if corner_coords is not None:
        arrays.append(np.asarray(corner_coords))
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape};".encode())
        h.update(memoryview(a).cast("B"))
    h.update(str(metric_name).encode())
    return h.hexdigest()


def _trusted_npz_mesh(z: dict[str, np.ndarray], metric, name: str) -> TetMesh | None:
    """The mesh of an .npz written by :func:`save_mesh` from a validated mesh, if its checksum
    still matches its arrays (then every check of ``from_arrays`` holds already); else None."""
    if CHECKSUM_KEY not in z:
        return None
    pts, tets, cc = z["points"], z["tets"], z.get("corner_coords")
    if pts.dtype != np.float64 or tets.dtype != np.int64 or (
            cc is not None and cc.dtype != np.float64):
        return None
    name_m = str(z["metric"]) if "metric" in z else ""
    params = z["metric_params"] if "metric_params" in z else np.zeros(0)
    if str(z[CHECKSUM_KEY]) != mesh_checksum(pts, tets, cc, name_m, params):
        return None
    kw = {} if metric is None else {"metric": metric}
    return TetMesh(points=pts, tets=tets, corner_coords=cc, name=name, validated=True, **kw)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _meshio_read(path: Path):
    """``meshio.read`` that can neither end the process (meshio calls ``sys.exit`` on a file it
    cannot parse) nor print: every failure becomes one :class:`MeshError`."""
    try:
        import meshio
    except ImportError as exc:
        raise MeshError(f"{path}: reading {path.suffix} files needs meshio, which is not "
                        "installed here; save the mesh as .npz instead") from exc
    said = io.StringIO()
    try:
        with contextlib.redirect_stdout(said), contextlib.redirect_stderr(said):
            return meshio.read(path)
    except (Exception, SystemExit) as exc:
        text = " ".join(said.getvalue().split())
        reason = "" if isinstance(exc, SystemExit) else _first_line(exc)
        if path.stat().st_size == 0:
            reason = "the file is empty"
        elif not reason:
            reason = (f"the file is truncated or not a {path.suffix} mesh"
                      + (f"; meshio: {text.removeprefix('Error: ')}" if text else ""))
        raise MeshError(f"{path}: cannot read this mesh file ({reason})") from None


def load_mesh(path: str | Path, check_manifold: bool = True) -> TetMesh:
    """Read a tet mesh: ``.npz`` (``points``, ``tets``, optional ``corner_coords``, ``metric``,
    ``metric_params``) or any volume format meshio reads (``.vtu``, ``.msh``, ``.mesh``, ...).
    Every unreadable file raises :class:`MeshError` (one line saying what the file should be)."""
    path = Path(path)
    check_input_file(path, "mesh")
    name = path.stem
    if path.suffix == ".npz":
        return _npz_mesh(_read_npz(path), path, check_manifold)
    m = _meshio_read(path)
    blocks = [c.data for c in m.cells if c.type == "tetra"]
    if not blocks:
        kinds = sorted({c.type for c in m.cells}) or ["none"]
        raise MeshError(
            f"{path}: no tetrahedra in this file (cells: {', '.join(kinds)}); "
            "mesh the volume first, e.g. with `flatbundle mesh`"
        )
    return _validated(path, lambda: TetMesh.from_arrays(
        m.points[:, :3], np.concatenate(blocks), name=name, check_manifold=check_manifold))


def _npz_mesh(z: dict[str, np.ndarray], path: Path, check_manifold: bool = True) -> TetMesh:
    """The mesh of the arrays of an .npz mesh file (trusted when its checksum matches)."""
    from .metric import metric_from_spec

    metric = None
    if "metric" in z:
        params = z["metric_params"].tolist() if "metric_params" in z else []
        try:
            metric = metric_from_spec(str(z["metric"]), params)
        except (ValueError, TypeError) as exc:
            raise MeshError(f"mesh file {path.name}: {exc}") from None
    if check_manifold:
        trusted = _trusted_npz_mesh(z, metric, path.stem)
        if trusted is not None:
            return trusted
    return _validated(path, lambda: TetMesh.from_arrays(
        z["points"], z["tets"], corner_coords=z.get("corner_coords"), metric=metric,
        name=path.stem, check_manifold=check_manifold))


def _validated(path: Path, make) -> TetMesh:
    """``make()``, its :class:`MeshError` prefixed with the file's name (the detail kept)."""
    try:
        return make()
    except MeshError as exc:
        raise MeshError(f"mesh file {path.name}: {exc}", detail=exc.detail) from exc


def _loop_arrays(loops, names, default_flip) -> dict[str, np.ndarray]:
    """The named loops (closed polylines or ``(polyline, closed)`` pairs), their names and the
    class a query without one means (loop names, "all" or "none") as .npz arrays."""
    if not len(loops) and default_flip is None:
        return {}
    pairs = [(np.asarray(lp[0] if isinstance(lp, tuple) else lp, np.float64).reshape(-1, 3),
              bool(lp[1]) if isinstance(lp, tuple) else True) for lp in loops]
    flip = [default_flip] if isinstance(default_flip, str) else list(default_flip or ["all"])
    return {"loop_points": np.concatenate([p for p, _ in pairs]) if pairs
            else np.zeros((0, 3)),
            "loop_counts": np.array([len(p) for p, _ in pairs], np.int64),
            "loop_closed": np.array([c for _, c in pairs], bool),
            "loop_names": np.array([str(x) for x in names][: len(pairs)], dtype=np.str_),
            "default_flip": np.array(flip, dtype=np.str_)}


def _named_loops(z: dict[str, np.ndarray]) -> tuple[list, list[str], tuple[str, ...] | str]:
    """(loops, names, default flip) of an .npz mesh (:func:`_loop_arrays`); none stored: no
    loops and "all"."""
    if "loop_counts" not in z:
        return [], [], "all"
    try:
        counts = np.asarray(z["loop_counts"], np.int64).ravel()
        pts = np.asarray(z["loop_points"], np.float64).reshape(-1, 3)
        if counts.sum() != len(pts) or (counts < 2).any():
            raise ValueError(f"{len(pts)} loop points, counts {counts.tolist()}")
        parts = np.split(pts, np.cumsum(counts)[:-1]) if len(counts) else []
        loops = [p if c else (p, False) for p, c in zip(parts, z["loop_closed"].tolist(),
                                                        strict=True)]
        flip = tuple(str(x) for x in np.atleast_1d(z["default_flip"]).tolist())
        names = [str(x) for x in np.atleast_1d(z["loop_names"]).tolist()]
    except (KeyError, ValueError, TypeError) as exc:
        raise MeshError(f"the named loops stored in this .npz are damaged ({exc})") from None
    return loops, names, flip[0] if flip in (("all",), ("none",)) else flip


def load_named_mesh(path: str | Path) -> tuple[TetMesh, list, list[str],
                                                tuple[str, ...] | str]:
    """:func:`load_mesh` and what :func:`save_mesh` stored beside the mesh: the named loops,
    their names and the default class (loop names, "all" or "none"); other files: none."""
    path = Path(path)
    if path.suffix != ".npz" or not path.is_file():
        return load_mesh(path), [], [], "all"
    z = _read_npz(path)
    return (_npz_mesh(z, path), *_named_loops(z))


def save_mesh(mesh: TetMesh, path: str | Path, loops=(), loop_names=(),
              default_flip: tuple[str, ...] | str | None = None) -> Path:
    """Write ``.npz`` (lossless, keeps gluing and metric, and the domain's named ``loops``,
    their ``loop_names`` and the ``default_flip`` class, so the saved mesh names classes as
    its domain does) or a meshio format (embedded only, no names), atomically (a killed write
    leaves the old file or none, never a truncated one)."""
    path = Path(path)
    if path.suffix == ".npz":
        data = {"points": mesh.points, "tets": mesh.tets,
                "metric": np.array(mesh.metric.name),
                "metric_params": np.asarray(mesh.metric.params, dtype=np.float64),
                **_loop_arrays(loops, loop_names, default_flip)}
        if mesh.corner_coords is not None:
            data["corner_coords"] = mesh.corner_coords
        if mesh.validated:
            data[CHECKSUM_KEY] = np.array(mesh_checksum(
                mesh.points, mesh.tets, mesh.corner_coords, mesh.metric.name,
                data["metric_params"]))
        with atomic_path(path) as tmp:
            np.savez_compressed(tmp, **data)
        return path
    if mesh.glued:
        raise MeshError(f"{path.suffix} cannot store a glued manifold; save it as .npz")
    import meshio

    said = io.StringIO()
    try:
        with atomic_path(path) as tmp, contextlib.redirect_stdout(said), \
                contextlib.redirect_stderr(said):
            meshio.write(tmp, meshio.Mesh(mesh.points, [("tetra", mesh.tets)]))
    except OSError:
        raise
    except (Exception, SystemExit) as exc:
        reason = _first_line(exc) if not isinstance(exc, SystemExit) else " ".join(
            said.getvalue().split()) or "meshio gave up"
        raise MeshError(f"{path}: cannot write a {path.suffix} mesh ({reason})") from None
    return path
