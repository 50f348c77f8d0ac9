"""Bridge to fTetWild through pytetwild, without importing pyvista (DESIGN.md §4).

pytetwild 0.4.x imports pyvista in its package ``__init__`` and its submodule does
``from pytetwild import PyfTetWildWrapper``. We locate the package directory with
:func:`importlib.util.find_spec` (which does not execute ``__init__``), load the compiled
extension ``PyfTetWildWrapper`` under a private package name, and execute ``pytetwild.py``
under that private name with its absolute import redirected to the private package, so the public
:func:`tetrahedralize` is used unchanged and pyvista is never imported.

fTetWild may write files into the working directory; every call runs inside a fresh temporary
directory, in a child process (:mod:`.isolated`: pytetwild holds the GIL, so only a process can
be stopped) that is killed after :func:`.isolated.time_limit` seconds, with the surface
translated near the origin (:func:`..mesh.volumes.exact_offset`: fTetWild never returned on a
sphere 1e9 from the origin).
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import platform
import sys
import time
import types
from pathlib import Path

import numpy as np

from ..mesh.errors import MeshError
from ..mesh.volumes import exact_offset
from . import isolated

_PRIVATE = "_flatbundle_pytetwild"
_MODULE: types.ModuleType | None = None


class TetWildUnavailable(MeshError):
    """pytetwild (fTetWild) cannot be loaded on this platform or is not installed."""


def _platform_hint() -> str:
    if sys.platform == "darwin":
        mac = platform.mac_ver()[0] or "?"
        arch = platform.machine()
        if arch != "arm64":
            return (f"pytetwild has no build for macOS {arch} (only macOS 15+ on Apple silicon); "
                    "mesh on another machine and load the .vtu/.npz mesh file instead")
        try:
            major = int(mac.split(".")[0])
        except ValueError:
            major = 0
        if major < 15:
            return (f"pytetwild needs macOS 15 or newer (this is macOS {mac}); "
                    "mesh on another machine and load the .vtu/.npz mesh file instead")
    return "install it with: pip install pytetwild==0.4.2"


def load_pytetwild() -> types.ModuleType:
    """Return pytetwild's ``pytetwild`` submodule, loaded without the package ``__init__``.

    Raises :class:`TetWildUnavailable` with a platform-specific hint when it cannot be loaded.
    """
    global _MODULE
    if _MODULE is not None:
        return _MODULE
    try:
        spec = importlib.util.find_spec("pytetwild")
    except (ImportError, ValueError):
        spec = None
    if spec is None or not spec.submodule_search_locations:
        raise TetWildUnavailable(f"pytetwild (fTetWild) is not installed: {_platform_hint()}")
    pkg_dir = Path(list(spec.submodule_search_locations)[0])
    ext = sorted(p for p in pkg_dir.glob("PyfTetWildWrapper*")
                 if p.suffix in (".so", ".pyd", ".dylib"))
    src = pkg_dir / "pytetwild.py"
    if not ext or not src.exists():
        raise TetWildUnavailable(
            f"pytetwild at {pkg_dir} has no compiled fTetWild for this platform: "
            f"{_platform_hint()}")
    pkg = types.ModuleType(_PRIVATE)
    pkg.__path__ = [str(pkg_dir)]
    try:
        ext_name = f"{_PRIVATE}.PyfTetWildWrapper"
        loader = importlib.machinery.ExtensionFileLoader(ext_name, str(ext[0]))
        espec = importlib.util.spec_from_file_location(ext_name, str(ext[0]), loader=loader)
        wrapper = importlib.util.module_from_spec(espec)
        loader.exec_module(wrapper)
    except (ImportError, OSError) as exc:
        raise TetWildUnavailable(
            f"the compiled fTetWild in {ext[0].name} cannot be loaded here ({exc}): "
            f"{_platform_hint()}") from exc
    pkg.PyfTetWildWrapper = wrapper
    code = src.read_text().replace("from pytetwild import PyfTetWildWrapper",
                                   f"from {_PRIVATE} import PyfTetWildWrapper")
    mod = types.ModuleType(f"{_PRIVATE}.pytetwild")
    mod.__file__ = str(src)
    sys.modules[_PRIVATE] = pkg
    sys.modules[ext_name] = wrapper
    try:
        exec(compile(code, str(src), "exec"), mod.__dict__)
    except Exception as exc:
        raise TetWildUnavailable(f"cannot load {src} without pyvista ({exc})") from exc
    if not hasattr(mod, "tetrahedralize"):
        raise TetWildUnavailable(f"{src} has no tetrahedralize(); pytetwild==0.4.2 is expected")
    sys.modules[mod.__name__] = mod
    _MODULE = mod
    return mod


def tetwild_available() -> bool:
    """True when fTetWild can be loaded on this machine."""
    try:
        load_pytetwild()
    except TetWildUnavailable:
        return False
    return True


def tetrahedralize_surface(
    V: np.ndarray,
    F: np.ndarray,
    edge_length_fac: float = 0.05,
    edge_length_abs: float | None = None,
    optimize: bool = True,
    stop_energy: float = 10.0,
    num_opt_iter: int = 80,
    epsilon: float = 1e-3,
    simplify: bool = True,
    coarsen: bool = False,
    num_threads: int = 2,
    quiet: bool = True,
    stats: dict | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Tetrahedralize the region enclosed by a triangle surface (V, F) with fTetWild.

    fTetWild keeps the tets whose generalized winding number w.r.t. (V, F) exceeds 1/2, so a
    surface made of an outer shell (outward) plus inner shells with reversed orientation yields
    the region between them. ``edge_length_fac`` is the ideal edge length relative to the
    bounding-box diagonal; ``edge_length_abs`` (same units as V) overrides it. ``optimize``,
    ``stop_energy`` (AMIPS energy target) and ``num_opt_iter`` control fTetWild's quality
    optimization; ``epsilon`` is the envelope relative to the bounding-box diagonal.

    Returns ``(points (n,3) float64, tets (m,4) int64)``; tets may be of either orientation
    (:meth:`TetMesh.from_arrays` reorients). When ``stats`` is a dict it receives ``seconds``.
    """
    load_pytetwild()
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int32)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        raise MeshError(f"surface must be V (n,3) and F (k,3) triangles, got {V.shape}, {F.shape}")
    shift = exact_offset(V)
    V = V - shift
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    vol = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)
    h = edge_length_abs or edge_length_fac * float(np.linalg.norm(np.ptp(V, axis=0)))
    opts = dict(edge_length_fac=float(edge_length_fac),
                edge_length_abs=None if edge_length_abs is None else float(edge_length_abs),
                optimize=bool(optimize), simplify=bool(simplify), epsilon=float(epsilon),
                stop_energy=float(stop_energy), coarsen=bool(coarsen),
                num_threads=int(num_threads), num_opt_iter=int(num_opt_iter),
                quiet=bool(quiet))
    t0 = time.perf_counter()
    out = isolated.call("tetwild", "_tetrahedralize_arrays", {"V": V, "F": F}, opts,
                        isolated.time_limit(len(F), isolated.expected_tets(vol, h)),
                        f"fTetWild on {len(F)} triangles")
    if stats is not None:
        stats["seconds"] = time.perf_counter() - t0
    pts = np.asarray(out["points"], dtype=np.float64) + shift
    tets = np.asarray(out["tets"], dtype=np.int64)
    if tets.size == 0:
        raise MeshError("fTetWild returned no tetrahedra: is the surface closed and does it "
                        "enclose a volume (outward orientation)?")
    return pts, tets


def _tetrahedralize_arrays(V: np.ndarray, F: np.ndarray, quiet: bool = True,
                           **opts) -> dict[str, np.ndarray]:
    """:func:`tetrahedralize_surface`'s fTetWild call, in the child process (:mod:`.isolated`),
    whose working folder is its own (fTetWild writes ``__tracked_surface.stl`` there)."""
    mod = load_pytetwild()
    try:
        pts, tets = mod.tetrahedralize(V, F, quiet=quiet, loglevel=6 if quiet else 3, **opts)
    except (RuntimeError, ValueError) as exc:
        raise MeshError(f"fTetWild failed on this surface: {exc}") from exc
    return {"points": np.asarray(pts, dtype=np.float64).reshape(-1, 3),
            "tets": np.asarray(tets, dtype=np.int64).reshape(-1, 4)}
