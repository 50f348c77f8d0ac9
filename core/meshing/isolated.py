"""External mesher calls in a child process that is killed at a deadline (issue 21).

gmsh's C++ calls and fTetWild (pytetwild holds the GIL) cannot be interrupted in-process: a
surface on which gmsh's ``classifySurfaces`` never returns would freeze the run. Every mesher
call therefore runs in a fresh child Python (:func:`call`): the inputs go to it through an
``.npz`` file in a private temporary folder, the resulting arrays come back the same way, and
the child is killed when it is not done after :func:`time_limit` seconds (:data:`BASE_SECONDS`,
or :data:`REMESH_BASE_SECONDS` for surface remeshing, plus :data:`PER_TRIANGLE` per input
triangle and :data:`PER_TET` per expected tet; ``$FLATBUNDLE_MESHER_TIMEOUT`` sets a fixed
limit in seconds). Past it :class:`..mesh.errors.MesherTimeout` is raised, and the
callers try the next mesher.

The child is started like the add-on's job child (``sys.executable``, which is Blender's own
Python inside Blender's job child): it loads only the modules it needs from this package's
folder, by path (no ``__init__`` of the package runs, so no ``bpy``, and it does not depend on
the name the package is installed under). It stays in its parent's process group (a killed job
takes it along), on Linux dies with its parent (``PR_SET_PDEATHSIG``), and on POSIX ends
itself :data:`CHILD_GRACE` seconds after its limit (``SIGALRM``, whose default action works
while C++ holds the GIL), should its parent be gone. The child works in its private folder
(``cwd`` of its start: fTetWild's ``__tracked_surface.stl`` goes there); no process ever
changes its working folder. Where no Python can be started, the call runs in-process, in the
caller's working folder.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..atomic import ORPHAN_AGE, process_gone
from ..mesh.errors import MeshError, MesherTimeout

#: the time limit of a mesher call: BASE_SECONDS + PER_TRIANGLE × input triangles +
#: PER_TET × expected tets (seconds). Ordinary calls take far less: the trefoil at coarse
#: 0.4 s, a 3k-triangle genus-2 solid at default 4 s, fTetWild on the trefoil at default 11 s
#: (23k tets, 0.5 ms a tet). Surface remeshing (classification and 2D meshing) takes about
#: 1 s for 45k triangles; it has the smaller base REMESH_BASE_SECONDS (its fallback, meshing
#: the surface as it is, is ordinary).
BASE_SECONDS = 60.0
REMESH_BASE_SECONDS = 20.0
PER_TRIANGLE = 2e-3
PER_TET = 2e-3
ENV_LIMIT = "FLATBUNDLE_MESHER_TIMEOUT"
FOLDER_PREFIX = "flatbundle-mesher-"
#: the child ends itself this many seconds after its limit (its parent kills it at the limit)
CHILD_GRACE = 5.0
_ROOT = Path(__file__).resolve().parents[2]  # the package's folder (it holds core/)
_PRIVATE = "_flatbundle_mesher"

_BOOT = """\
import signal, sys, types
if sys.platform.startswith("linux"):
    try:
        import ctypes
        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except Exception:
        pass
if hasattr(signal, "setitimer"):  # its own deadline, should its parent be gone (macOS)
    signal.signal(signal.SIGALRM, signal.SIG_DFL)
    signal.setitimer(signal.ITIMER_REAL, float(sys.argv[4]))
root, name = sys.argv[1], sys.argv[2]
import json
parent = json.loads(sys.argv[3])  # the caller's sys.path (Blender adds its extensions' there)
sys.path[:] = parent + [p for p in sys.path if p not in parent]
for sub in ("", ".core", ".core.mesh", ".core.meshing"):
    m = types.ModuleType(name + sub)
    m.__path__ = [root + sub.replace(".", "/")]
    sys.modules[name + sub] = m
import importlib
mod = importlib.import_module(name + ".core.meshing.isolated")
sys.exit(mod.child_main(sys.argv[5:]))
"""


def remove_stale_folders(root: str | Path | None = None) -> list[Path]:
    """Remove what killed runs left in the temporary folder ``root`` (default: the system's):
    mesher folders (``flatbundle-mesher-<pid>-*``) whose process is gone, and empty
    ``flatbundle-tetwild-*`` folders (of versions that made them there) older than
    :data:`..atomic.ORPHAN_AGE`. Returns them."""
    root = Path(tempfile.gettempdir() if root is None else root)
    removed = []
    try:
        folders = [p for p in root.iterdir() if p.name.startswith(("flatbundle-mesher-",
                                                                    "flatbundle-tetwild-"))]
    except OSError:
        return removed
    now = time.time()
    for p in folders:
        try:
            if not p.is_dir() or p.is_symlink():
                continue
            if p.name.startswith(FOLDER_PREFIX):
                pid = p.name[len(FOLDER_PREFIX):].split("-")[0]
                if pid.isdigit() and process_gone(int(pid)):
                    shutil.rmtree(p, ignore_errors=True)
                    removed.append(p)
            elif not any(p.iterdir()) and now - p.stat().st_mtime > ORPHAN_AGE:
                p.rmdir()
                removed.append(p)
        except OSError:
            continue
    return removed


def time_limit(triangles: int = 0, tets: float = 0.0, base: float = BASE_SECONDS) -> float:
    """Seconds a mesher call may take: ``$FLATBUNDLE_MESHER_TIMEOUT`` when set, else
    ``base + PER_TRIANGLE·triangles + PER_TET·tets``."""
    text = os.environ.get(ENV_LIMIT, "").strip()
    if text:
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if value > 0 and np.isfinite(value):
            return value
    return base + PER_TRIANGLE * float(triangles) + PER_TET * float(tets)


def expected_tets(volume: float, size: float) -> float:
    """About how many tets of edge ``size`` fill ``volume`` (a regular tet: size³/(6√2))."""
    if not size > 0:
        return 0.0
    return abs(float(volume)) / (size**3 / (6 * 2**0.5))


def call(module: str, function: str, arrays: dict[str, np.ndarray], options: dict,
         limit: float, what: str) -> dict[str, np.ndarray]:
    """Run ``<package>.core.meshing.<module>.<function>(**arrays, **options)`` (it returns a
    dict of arrays) in a child process and return its arrays. Its :class:`MeshError` is raised
    here again (same message and detail); a child that crashes is a :class:`MeshError`, one
    that is not done after ``limit`` seconds is killed: :class:`MesherTimeout` (``what`` names
    the call in the message)."""
    remove_stale_folders()
    folder = Path(tempfile.mkdtemp(prefix=f"{FOLDER_PREFIX}{os.getpid()}-"))
    try:
        np.savez(folder / "in.npz", **arrays)
        (folder / "call.json").write_text(json.dumps(
            {"module": module, "function": function, "options": options}))
        t0 = time.perf_counter()
        try:
            with open(folder / "stderr.txt", "wb") as err:
                proc = subprocess.Popen(
                    [sys.executable, "-c", _BOOT, str(_ROOT), _PRIVATE, json.dumps(sys.path),
                     repr(float(limit) + CHILD_GRACE), str(folder)], stdin=subprocess.DEVNULL,
                    stdout=subprocess.DEVNULL,
                    stderr=err, cwd=folder)
        except OSError:  # no Python to start here (an embedded interpreter): in-process
            child_main([str(folder)])
            return _result(folder, 0, what, time.perf_counter() - t0)
        try:
            code = proc.wait(timeout=limit)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            raise MesherTimeout(f"{what} did not finish within {limit:.4g} s and was stopped",
                                seconds=limit) from None
        except BaseException:  # Ctrl-C, a job cancelled: the child goes too
            proc.kill()
            proc.wait()
            raise
        return _result(folder, code, what, time.perf_counter() - t0)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _result(folder: Path, code: int, what: str, seconds: float) -> dict[str, np.ndarray]:
    error = folder / "error.json"
    if error.exists():
        e = json.loads(error.read_text())
        raise _error_class(e)(e["message"], detail=e.get("detail", ""))
    if code != 0 or not (folder / "out.npz").exists():
        tail = (folder / "stderr.txt").read_text(errors="replace").strip().splitlines()
        why = f": {tail[-1][:200]}" if tail else ""
        raise MeshError(f"{what} crashed after {seconds:.3g} s (exit code {code}){why}")
    with np.load(folder / "out.npz", allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _error_class(e: dict) -> type[MeshError]:
    """The child's :class:`MeshError` subclass (e.g. ``GmshUnavailable``) by its module and
    name, else :class:`MeshError`."""
    import importlib

    try:
        cls = getattr(importlib.import_module(f"{__package__}.{e.get('module')}"),
                      str(e.get("type")), MeshError)
    except ImportError:
        return MeshError
    return cls if isinstance(cls, type) and issubclass(cls, MeshError) \
        and cls is not MesherTimeout else MeshError


def child_main(argv: list[str]) -> int:
    """The child's side of :func:`call`: read the call, run it, write ``out.npz`` (or
    ``error.json`` for a :class:`MeshError`)."""
    import importlib

    folder = Path(argv[0])
    spec = json.loads((folder / "call.json").read_text())
    with np.load(folder / "in.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    mod = importlib.import_module(f"{__package__}.{spec['module']}")
    try:
        out = getattr(mod, spec["function"])(**arrays, **spec["options"])
    except MeshError as exc:
        (folder / "error.json").write_text(json.dumps(
            {"message": exc.template, "detail": getattr(exc, "detail", ""),
             "module": spec["module"], "type": type(exc).__name__}))
        return 0
    np.savez(folder / "part.npz", **out)
    os.replace(folder / "part.npz", folder / "out.npz")
    return 0


def _probe(exit_code: int = -1, sleep: float = 0.0) -> dict[str, np.ndarray]:
    """A self-check of the child (tests): which heavy modules it loaded; ``sleep`` seconds
    first, and ``exit_code`` ≥ 0 ends it abruptly as a crashing mesher would (HXT's abort)."""
    time.sleep(sleep)
    if exit_code >= 0:
        os._exit(exit_code)
    return {"loaded": np.array([m for m in ("bpy", "scipy", "gmsh", "flatbundle")
                                if m in sys.modules], dtype=str),
            "modules": np.array(len(sys.modules))}
