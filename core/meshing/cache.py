"""The on-disk mesh cache of the meshers (fTetWild and gmsh).

A meshed domain is stored as ``<key>.npz`` (``points``, ``tets``, mesher ``seconds``) under
:func:`cache_dir` / ``meshes``, ``$FLATBUNDLE_CACHE`` or ``~/.cache/flatbundle``; the key is a
SHA-256 of ``CACHE_VERSION``, the meshing parameters (mesher and its version included) and the
input surface (:func:`mesh_cache_key`). An entry whose mesh passed validation holds the validated
(oriented) arrays and their ``validated_checksum`` (:func:`entry_checksum`, the digest
:func:`..mesh.files.save_mesh` writes): a hit whose arrays still match it skips the manifold
check (the domain's own checks, components, boundary and volume, still run); an entry without
it, or whose arrays no longer match, is validated in full and, if it passes, rewritten with it;
if it fails, the entry is removed with one warning and the domain is meshed again with the same
parameters (only the mesher's own output, stored with its error, counts as the mesher's
failure: :func:`cached_mesh`).

Nothing in the cache can stop a run: a damaged entry (truncated, empty, not an archive) is
removed and meshed again with one warning line; a folder that cannot be written means no
caching (one warning); writes are atomic (a temporary file, then one rename) and the
temporary files of killed writes are removed. The cache holds at most :func:`cache_limit`
bytes (``$FLATBUNDLE_CACHE_MAX_MB``, default :data:`DEFAULT_LIMIT_MB`): the least recently
used entries go first (a read refreshes an entry's time). :func:`clear_cache` empties it
(``flatbundle cache --clear``, the add-on's Clear Mesh Cache button).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import zipfile
import zlib
from pathlib import Path

import numpy as np

from ..atomic import ORPHAN_AGE, atomic_path, remove_stale_temps
from ..mesh.files import CHECKSUM_KEY, mesh_checksum
from ..mesh.metric import EUCLIDEAN
from ..mesh.tetmesh import MeshError, TetMesh
from ..progress import warn

CACHE_VERSION = "domains-1"
#: default size limit of the mesh cache in megabytes (``$FLATBUNDLE_CACHE_MAX_MB``)
DEFAULT_LIMIT_MB = 1024


def cache_dir() -> Path:
    """``$FLATBUNDLE_CACHE`` or ``~/.cache/flatbundle`` (the mesh cache lives in meshes/)."""
    env = os.environ.get("FLATBUNDLE_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "flatbundle"


def meshes_dir() -> Path:
    return cache_dir() / "meshes"


def cache_limit() -> int:
    """The cache's size limit in bytes (``$FLATBUNDLE_CACHE_MAX_MB``; 0 keeps nothing)."""
    text = os.environ.get("FLATBUNDLE_CACHE_MAX_MB", "")
    try:
        mb = float(text) if text.strip() else DEFAULT_LIMIT_MB
    except ValueError:
        mb = DEFAULT_LIMIT_MB
    return int(max(mb, 0.0) * 2**20)


def mesh_cache_key(V: np.ndarray, F: np.ndarray, params: dict) -> str:
    h = hashlib.sha256()
    h.update(CACHE_VERSION.encode())
    h.update(json.dumps({k: params[k] for k in sorted(params) if k != "num_threads"},
                        sort_keys=True, default=float).encode())
    h.update(np.ascontiguousarray(np.round(V, 12), dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(F, dtype=np.int64).tobytes())
    return h.hexdigest()[:32]


def _entries(folder: Path) -> list[Path]:
    try:
        return [p for p in folder.iterdir() if p.suffix == ".npz" and not _TEMP.match(p.name)
                and p.is_file()]
    except OSError:
        return []


#: the cache's temporary files, also those of older versions (no leading dot)
_TEMP = re.compile(r"^\.?[0-9a-f]{32}\.tmp(?P<pid>\d+)\.npz$")


def remove_orphans(folder: Path | None = None) -> list[Path]:
    """Remove the temporary files of writes that were killed (their process is gone, or
    they are older than :data:`..atomic.ORPHAN_AGE`); return them."""
    return remove_stale_temps(meshes_dir() if folder is None else Path(folder),
                              age=ORPHAN_AGE, pattern=_TEMP)


def prune(limit: int | None = None, keep: Path | None = None) -> list[Path]:
    """Remove the least recently used entries until the cache holds at most ``limit`` bytes
    (default :func:`cache_limit`); ``keep`` (the entry just written) stays. Returns them."""
    limit = cache_limit() if limit is None else limit
    stats = []
    for p in _entries(meshes_dir()):
        with contextlib.suppress(OSError):
            st = p.stat()
            stats.append((st.st_mtime, st.st_size, p))
    total = sum(size for _, size, _ in stats)
    removed = []
    for _, size, p in sorted(stats, key=lambda t: t[0]):
        if total <= limit:
            break
        if keep is not None and p == keep:
            continue
        with contextlib.suppress(OSError):
            p.unlink()
            total -= size
            removed.append(p)
    return removed


def cache_stats() -> dict:
    """``{"folder", "entries", "bytes", "limit_bytes"}`` of the mesh cache."""
    entries = _entries(meshes_dir())
    size = 0
    for p in entries:
        with contextlib.suppress(OSError):
            size += p.stat().st_size
    return {"folder": str(meshes_dir()), "entries": len(entries), "bytes": size,
            "limit_bytes": cache_limit()}


def clear_cache() -> dict:
    """Remove every cached mesh (and temporary files); returns ``{"removed", "bytes",
    "folder"}``. Files that cannot be removed stay (and are counted out)."""
    folder = meshes_dir()
    removed = size = 0
    try:
        files = [p for p in folder.iterdir() if p.suffix == ".npz" and p.is_file()]
    except OSError:
        files = []
    for p in files:
        try:
            n = p.stat().st_size
            p.unlink()
        except OSError:
            continue
        removed += 1
        size += n
    return {"removed": removed, "bytes": size, "folder": str(folder)}


def entry_checksum(points: np.ndarray, tets: np.ndarray) -> str:
    """The ``validated_checksum`` of a validated Euclidean mesh's arrays (as
    :func:`..mesh.files.save_mesh` writes it for ``TetMesh(points, tets)``)."""
    return mesh_checksum(points, tets, None, EUCLIDEAN.name,
                         np.asarray(EUCLIDEAN.params, dtype=np.float64))


#: an entry holding a fresh mesh that failed validation carries the error under this key
FAILED_KEY = "failed_validation"
#: every entry names its own key (its file's stem): a file copied or renamed onto another
#: request's name is found out
KEY_KEY = "cache_key"


def load_entry(path: Path) -> tuple[np.ndarray, np.ndarray, float, bool, str | None] | None:
    """(points, tets, seconds, trusted, failed) of a cache entry, or None if there is none;
    ``trusted`` when the entry carries the checksum of a validated mesh and its arrays still
    match it; ``failed``: the validation error of the mesher's own output stored there (the
    arrays must match the checksum stored with it), else None. A damaged entry is removed
    (one warning) and counts as none. A read refreshes the entry's time (LRU)."""
    if not path.exists():
        return None
    try:
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as z:
            pts, tets, sec = z["points"], z["tets"], float(z["seconds"])
            checksum = str(z[CHECKSUM_KEY]) if CHECKSUM_KEY in z.files else None
            failed = str(z[FAILED_KEY]) if FAILED_KEY in z.files else None
            key = str(z[KEY_KEY]) if KEY_KEY in z.files else path.stem
        if key != path.stem:
            raise ValueError(f"it holds the mesh of another request, {key}")
        if pts.ndim != 2 or pts.shape[1] != 3 or tets.ndim != 2 or tets.shape[1] != 4:
            raise ValueError(f"arrays of shape {pts.shape} and {tets.shape}")
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, KeyError,
            AttributeError) as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        drop(path)
        warn(f"the cached mesh {path.name} was damaged ({reason}); it was removed and the "
             "domain is meshed again")
        return None
    with contextlib.suppress(OSError):
        os.utime(path)
    trusted = (checksum is not None and pts.dtype == np.float64 and tets.dtype == np.int64
               and checksum == entry_checksum(pts, tets))
    if failed is not None and not trusted:
        failed = None  # a failure note on other arrays than the mesher's: validate them
    return pts, tets, sec, trusted and failed is None, failed


def drop(path: Path) -> None:
    """Remove a cache entry if it can be removed."""
    with contextlib.suppress(OSError):
        path.unlink()


def store_entry(path: Path, points: np.ndarray, tets: np.ndarray, seconds: float,
                validated: bool = False, failed: str | None = None) -> bool:
    """Write a cache entry atomically (with the :func:`entry_checksum` when ``validated``: the
    arrays are those of a validated :class:`.TetMesh`; or ``failed``: the mesher's output, with
    its checksum and the validation error it raised), remove orphaned temporary files and
    prune to the size limit; a cache that cannot be written is skipped with one warning.
    Returns success."""
    path = Path(path)
    extra = {CHECKSUM_KEY: np.array(entry_checksum(points, tets))} \
        if validated or failed is not None else {}
    if failed is not None:
        extra[FAILED_KEY] = np.array(failed)
    extra[KEY_KEY] = np.array(path.stem)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_orphans(path.parent)
        with atomic_path(path) as tmp:
            np.savez_compressed(tmp, points=points, tets=tets, seconds=float(seconds), **extra)
    except OSError as exc:
        warn(f"the mesh cache in {path.parent} cannot be written ({exc.strerror or exc}); "
             "this mesh is not cached")
        return False
    prune(keep=path)
    return True


def cached_mesh(path: Path, use_cache: bool, info: dict, seconds_key: str, mesh_fn,
                 validate) -> TetMesh:
    """The validated mesh of the entry at ``path``, or of ``mesh_fn(stats)`` (then stored
    there). ``validate(points, tets, trusted) -> TetMesh`` raises :class:`MeshError`; with
    ``trusted`` (the entry's checksum matches) it may skip the manifold check.

    Only the mesher's own output can fail for the caller (who then remeshes with other
    parameters): a fresh mesh that fails is stored with its error (:data:`FAILED_KEY`), so
    the same request fails again at once, and the error propagates. A cached mesh that fails
    (another domain's mesh, an edited entry) is the cache's fault: it is removed with one
    warning and the domain is meshed again with the same parameters, so what a run computes
    never depends on the cache's history."""
    if use_cache:
        hit = load_entry(path)
        if hit is not None:
            pts, tets, sec, trusted, failed = hit
            if failed is not None:
                info.update({"cached": True, "seconds": 0.0, seconds_key: sec})
                raise MeshError(failed)
            try:
                mesh = validate(pts, tets, trusted=trusted)
            except MeshError as exc:
                drop(path)
                warn(f"the cached mesh {path.name} does not fit this domain "
                     f"({str(exc).splitlines()[0][:160]}); it was removed and the domain is "
                     "meshed again")
            else:
                info.update({"cached": True, "seconds": 0.0, seconds_key: sec})
                if not trusted:  # an old or edited entry that passed: next time it is trusted
                    store_entry(path, mesh.points, mesh.tets, sec, validated=True)
                return mesh
    st: dict = {}
    pts, tets = mesh_fn(st)
    info.update({"cached": False, "seconds": st["seconds"], seconds_key: st["seconds"]})
    try:
        mesh = validate(pts, tets, trusted=False)
    except MeshError as exc:
        if use_cache:
            store_entry(path, np.asarray(pts, np.float64), np.asarray(tets, np.int64),
                        st["seconds"], failed=str(exc))
        raise
    if use_cache:
        store_entry(path, mesh.points, mesh.tets, st["seconds"], validated=mesh.validated)
    return mesh


def replace_failed_entry(points: np.ndarray, tets: np.ndarray, info: dict,
                         use_cache: bool) -> None:
    """After a remeshing retry, the first attempt's entry (``info["replaces"]``: its mesh
    failed validation) gets the mesh that passed, so the same request is served at once."""
    if use_cache and info.get("replaces"):
        store_entry(Path(info["replaces"]), points, tets, info.get("seconds", 0.0),
                    validated=True)
