"""One pipeline job from a JSON spec: the entry point of the Blender add-on's child process.

``python -m flatbundle.core.app.job SPEC.json OUT_DIR`` reads the spec, writes one JSON object
per line to stdout (``{"stage": str, "fraction": float}`` while running, then ``{"done": true}`` or
``{"error": "one sentence", ...}``: :func:`error_message`, the setting at fault as data) and its
results to ``OUT_DIR/result.json`` (summary) and ``OUT_DIR/result.npz`` (arrays). Exit code 0 on
success, 2 on bad input, 1 on a bug.

``python -m flatbundle.core.app.child --serve WORKDIR`` is the persistent child (:mod:`.server`,
started through :mod:`.child`): one request ``{"id": "r1", "spec": {...}}`` (or
``{"quit": true}``) per line on stdin; per request the same progress lines with its ``"id"``,
the results in ``WORKDIR/<id>/``, then ``{"id", "done": true}`` or ``{"id", "error"}``. It
keeps the Pipelines of the last two sources, so a new eigen index or class skips meshing,
topology and (same class and order) the factorization; it exits at the end of stdin or when
its parent dies.

The spec (all keys but ``source`` optional)::

    {"action": "analyze" | "compute",
     "source": {"kind": "preset", "name": "trefoil"}
             | {"kind": "surface", "path": "surface.npz", "name": "Torus"}  # vertices, triangles
             | {"kind": "mesh", "path": "M.npz" | "M.vtu"},  # a tetrahedral mesh file
     "domain": "solid" | "box" | "ball", "mesher": "auto" | "gmsh" | "tetwild" | null,
     "resolution": "coarse" | "preview" | "default" | "fine" | "adaptive" | N | {sizes} | null,
     "order": 1 | 2, "k": 10, "eigen": 0, "holonomy": [1, 0, ...] | null,
     "crossings": "resolve" | "raw",  # near-crossings of the zero set decided (default) or not
     "cut": false,  # compute: also the harmonic cut of the class (paper §10.3)
     "cut_phi": 0.5,  # the cut's level φ (mod 1)
     "cocycle": false,  # compute: also the class's cocycle (its triangles, paper Fig. 5)
     "phases": [0.3, ...] | null, "roots": [1, ...] | null}  # compute a character instead

Every field's type and range is checked before any work (:func:`check_spec`): a bad one is
``{"error"}`` naming it, exit code 2.

With ``phases`` (turns, one per free generator of H_1, as ``phase_generators`` of an analyze
names them) or ``roots``, compute solves the complex bundle of that character (paper §8): its
eigenfunction's nodal curves come back as ``curve_*`` arrays (``"section": "complex"``), or the
zero surface where the character is real (phase ½: ``"section": "real"``).

:func:`run_job` is the same job in-process (the add-on's blocking ``execute()``): it returns
``(summary, arrays)``; the server calls it with its cache of opened sources.
"""

from __future__ import annotations

import json
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..errors import InputError, Phrased
from ..mesh.tetmesh import MeshError
from ..meshing import DOMAINS
from ..meshing.resolution import ResolutionError
from ..progress import CancelCheck, Cancelled, Progress, throttled
from ..stages.surfaces.surftopo import mismatched_edges
from .meshplan import MeshPlan
from .pipeline import CROSSINGS, Pipeline
from .query import Query
from .report import (
    atomic_path,
    dumps,
    jsonable,
    spectrum_report,
    surface_report,
    topology_summary,
)
from .source_spec import SourceSpec
from .sources import Source, UsageError


class JobError(InputError):
    """The job cannot run on this input; the message is one sentence for the user, and a bad
    spec field is its ``field`` (the spec's key, ``source.<key>`` for the source's) and
    ``value``."""


def _surface_arrays(obj) -> tuple[np.ndarray, np.ndarray] | None:
    """(V, F) of a surface-like object (attributes vertices/triangles or faces, or a tuple)."""
    if obj is None:
        return None
    if isinstance(obj, tuple | list) and len(obj) == 2:
        v, f = obj
    else:
        v = getattr(obj, "vertices", getattr(obj, "points", None))
        f = getattr(obj, "triangles", getattr(obj, "faces", None))
    if v is None or f is None:
        return None
    return np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)


def zero_surface_arrays(surf) -> dict[str, np.ndarray]:
    """The display arrays of a zero surface: ``surface_vertices`` (k,3), ``surface_triangles``
    (f,3) and ``surface_seam`` (s,2): the vertex pairs of its orientation seam on the display
    triangles (:func:`..stages.surfaces.surftopo.mismatched_edges`), where a renderer must split
    normals."""
    F = np.asarray(surf.triangles, dtype=np.int64)
    return {"surface_vertices": np.asarray(surf.vertices, dtype=np.float64),
            "surface_triangles": F, "surface_seam": mismatched_edges(F)}


def _domain_extras(domain, show_surfaces: bool) -> dict[str, np.ndarray]:
    """Display geometry of a domain: its obstacle/tube surfaces (if asked) and box corners."""
    arrays: dict[str, np.ndarray] = {}
    surfaces = getattr(domain, "surfaces", None) if show_surfaces else None
    pieces = [s for s in (_surface_arrays(t) for t in (surfaces or [])) if s is not None]
    if pieces:  # tubes and obstacles; for a solid, its boundary (drawn see-through)
        offset = np.cumsum([0] + [len(v) for v, _ in pieces])
        arrays["tube_vertices"] = np.concatenate([v for v, _ in pieces])
        arrays["tube_triangles"] = np.concatenate(
            [f + o for (_, f), o in zip(pieces, offset[:-1], strict=True)])
    box = getattr(domain, "box", None)
    if box is not None:
        if not isinstance(box, np.ndarray | list | tuple):
            box = [getattr(box, "lo", getattr(box, "min", None)),
                   getattr(box, "hi", getattr(box, "max", None))]
        try:
            arr = np.asarray(box, dtype=np.float64)
        except (TypeError, ValueError):
            arr = None
        if arr is not None and arr.shape == (2, 3):
            arrays["box"] = arr
    ball = getattr(domain, "ball", None)
    if ball is not None:
        center, radius = ball
        arrays["ball"] = np.append(np.asarray(center, dtype=np.float64).ravel()[:3],
                                   float(radius))
    return arrays


def _is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_number(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and bool(np.isfinite(x))


def _list_of(test: Callable[[object], bool]) -> Callable[[object], bool]:
    return lambda x: isinstance(x, list) and all(test(v) for v in x)


def _optional(test: Callable[[object], bool]) -> Callable[[object], bool]:
    return lambda x: x is None or test(x)


def _resolution_ok(x) -> bool:
    """The rule of :meth:`.meshplan.MeshPlan.parse` (the one parser; :func:`open_pipeline`
    builds the value)."""
    try:
        MeshPlan.parse(x)
    except ResolutionError:
        return False
    return True


#: the spec's optional fields: (test, what it must be); ``source`` is checked apart
SPEC_FIELDS: dict[str, tuple[Callable[[object], bool], str]] = {
    "action": (lambda x: x in ("analyze", "compute"), '"analyze" or "compute"'),
    "domain": (lambda x: x in DOMAINS, '"solid", "box" or "ball"'),
    "resolution": (_resolution_ok, "a level name, \"adaptive\", a positive number, an object "
                   "of mesh parameters or null"),
    "mesher": (_optional(lambda x: x in ("auto", "gmsh", "tetwild")),
               '"auto", "gmsh", "tetwild" or null'),
    "order": (lambda x: _is_int(x) and x in (1, 2), "1 or 2"),
    "k": (lambda x: _is_int(x) and x >= 1, "a positive integer"),
    "eigen": (lambda x: _is_int(x) and x >= 0, "a non-negative integer"),
    "holonomy": (_optional(_list_of(lambda v: _is_int(v) and v in (0, 1))),
                 "a list of 0/1 integers or null"),
    "crossings": (lambda x: x in CROSSINGS, " or ".join(f'"{c}"' for c in CROSSINGS)),
    "cut": (lambda x: isinstance(x, bool), "true or false"),
    "cocycle": (lambda x: isinstance(x, bool), "true or false"),
    "cut_phi": (_is_number, "a finite number"),
    "phases": (_optional(_list_of(_is_number)), "a list of finite numbers or null"),
    "roots": (_optional(_list_of(_is_int)), "a list of integers or null"),
}
#: the source's fields by kind: (required, optional); each a field -> (test, what)
_TEXT = (lambda x: isinstance(x, str) and x != "", "a non-empty string")
_NAME = (_optional(lambda x: isinstance(x, str)), "a string or null")
SOURCE_FIELDS: dict[str, tuple[dict, dict]] = {
    "preset": ({"name": _TEXT}, {}),
    "surface": ({"path": _TEXT}, {"name": _NAME}),
    "mesh": ({"path": _TEXT}, {"name": _NAME}),
    "curves": ({"path": _TEXT, "tube_radius": (lambda x: _is_number(x) and x > 0,
                                               "a finite positive number")},
               {"name": _NAME, "names": (_optional(_list_of(lambda v: isinstance(v, str))),
                                         "a list of strings or null")}),
}


def _short(x) -> str:
    text = json.dumps(x, default=str)
    return text if len(text) <= 60 else text[:57] + "..."


def check_spec(spec) -> dict:
    """``spec`` after checking every field's type and range at the door (the rule: each key
    of :data:`SPEC_FIELDS` absent or as stated there, ``source`` an object of a kind of
    :data:`SOURCE_FIELDS` with its fields); :class:`JobError` naming the first bad field."""
    if not isinstance(spec, dict):
        raise JobError(f"The job spec must be a JSON object, not {type(spec).__name__} "
                       f"{_short(spec)}.")
    for key, (test, what) in SPEC_FIELDS.items():
        if key in spec and not test(spec[key]):
            raise JobError(f"The job spec's {key!r} must be {what}, not {_short(spec[key])}.",
                           field=key, value=_short(spec[key]))
    source = spec.get("source")
    kinds = ", ".join(SOURCE_FIELDS)
    if not isinstance(source, dict) or source.get("kind") not in SOURCE_FIELDS:
        got = _short(source.get("kind") if isinstance(source, dict) else source)
        raise JobError(f"The job spec's 'source' must be an object with a 'kind' ({kinds}), "
                       f"not {got}.", field="source", value=got, allowed=list(SOURCE_FIELDS))
    required, optional = SOURCE_FIELDS[source["kind"]]
    for key, (test, what) in {**required, **optional}.items():
        if (key in required or key in source) and not test(source.get(key)):
            raise JobError(f"The job spec's 'source.{key}' must be {what}, not "
                           f"{_short(source.get(key))}.", field=f"source.{key}",
                           value=_short(source.get(key)))
    return spec


def open_pipeline(source: SourceSpec, progress: Progress, cancel: CancelCheck
                  ) -> tuple[Source, Pipeline]:
    """The source (meshed or loaded) and a fresh Pipeline on it."""
    progress("meshing", 0.0)
    src = source.open()
    progress("topology", 0.0)
    return src, src.pipeline(progress=progress, cancel=cancel)


def run_job(spec: dict, progress: Progress | None = None,
            cancel: CancelCheck | None = None, sources=None
            ) -> tuple[dict, dict[str, np.ndarray]]:
    """Run an ``analyze`` (mesh + topology) or ``compute`` (whole pipeline) job.

    Returns a JSON-able summary ``{"action", "topology", "generators", "holonomy", "mesh",
    "reused", "timings", ...}`` plus, for ``compute``, ``"eigenvalues"``, ``"surface"`` (its
    topology dict) and optionally ``"cut"``, and arrays ``surface_vertices`` (k,3),
    ``surface_triangles`` (f,3), ``surface_seam`` (:func:`zero_surface_arrays`), ``cut_*``,
    ``tube_*``, ``box``, ``ball``. Raises
    :class:`JobError` (bad input, one sentence) or :class:`Cancelled`.

    ``sources``: a cache with ``open(spec, progress, cancel) -> (source, pipeline, reused)``
    (:class:`.server.SourceCache`); without it the source is opened afresh. ``"reused"`` says
    whether the pipeline came from that cache, ``"timings"`` the seconds of the stages this
    job ran (a stage missing from it was reused).
    """
    from ..stages.surfaces.cuts import CutError

    progress = progress or (lambda stage, fraction: None)
    cancel = cancel or (lambda: False)

    def prog(stage: str, fraction: float) -> None:
        progress(stage, fraction)
        if cancel():
            raise Cancelled("cancelled")

    t0 = time.perf_counter()
    action = check_spec(spec).get("action", "compute")
    try:
        if sources is None:
            (src, pipe), reused = open_pipeline(SourceSpec.from_json(spec), prog, cancel), False
        else:
            src, pipe, reused = sources.open(spec, prog, cancel)
        before = dict(pipe.timings)
        mesh = pipe.mesh
        arrays = _domain_extras(src.domain, (spec.get("source") or {}).get("kind") in (
            "preset", "curves"))
        summary: dict = {"action": action,
                         "mesh": {"tets": int(mesh.n_tets), "vertices": int(mesh.n_vertices),
                                  **{k: str(src.domain.info[k]) for k in ("mesher",
                                     "mesher_reason") if k in src.domain.info}},
                         "topology": jsonable(topology_summary(mesh, pipe.topology, pipe.basis)),
                         "generators": pipe.generator_names}
        summary["topology"]["generator_names"] = pipe.generator_names
        rank = int(pipe.topology.h1_rank)
        summary["phase_generators"] = pipe.phase_loops or [f"free generator {j + 1}"
                                                           for j in range(rank)]
        if action == "analyze":
            summary["holonomy"] = list(pipe.default_class)
        elif spec.get("phases") is not None or spec.get("roots") is not None:
            summary.update(_character_compute(pipe, spec, arrays))
        else:
            q = Query.from_json(spec)
            if pipe.basis.n == 0 and q.eigen == 0:
                raise JobError(
                    "This domain has H^1(M; Z2) = 0, so it carries no nontrivial real line "
                    "bundle and the trivial ground state (a constant) has no zero surface.")
            pipe.crossings = q.crossings
            result = pipe.run(q.holonomy_list, order=q.order, k=q.k, eigen=q.eigen)
            summary["holonomy"] = list(result.holonomy)
            summary["class"] = result.class_name
            summary["eigenvalues"] = [float(x) for x in result.eigenvalues]
            gap = spectrum_report(result.spectrum, q.eigen)
            for key in ("eigenvalue_gap", "eigenvalue_near", "eigenvalue_note"):
                if key in gap:
                    summary[key] = gap[key]
            surf = result.surface
            summary["surface"] = jsonable(surface_report(surf))
            arrays.update(zero_surface_arrays(surf))
            if spec.get("cocycle"):
                from .cocycle import cocycle_surface

                coc = cocycle_surface(pipe.mesh, pipe.bundle(result.holonomy).phase)
                summary["cocycle"] = coc.topology()
                arrays["cocycle_vertices"] = np.asarray(coc.vertices, dtype=np.float64)
                arrays["cocycle_triangles"] = np.asarray(coc.triangles, dtype=np.int64)
            if spec.get("cut"):
                prog("cut", 0.9)
                try:
                    cut, _ = pipe.cut(result.holonomy, float(spec.get("cut_phi", 0.5)))
                    if len(cut.triangles) == 0:
                        raise CutError("the harmonic cut of the chosen class is empty on this "
                                       "mesh")
                except (CutError, ValueError) as exc:
                    summary.setdefault("notes", []).append(_sentence(str(exc)))
                else:
                    summary["cut"] = jsonable(surface_report(cut))
                    arrays["cut_vertices"] = np.asarray(cut.vertices, dtype=np.float64)
                    arrays["cut_triangles"] = np.asarray(cut.triangles, dtype=np.int64)
    except (JobError, Cancelled):
        raise
    except (ValueError, MeshError, UsageError) as exc:
        if cancel():
            raise Cancelled("cancelled") from exc
        raise JobError(_sentence(str(exc))) from exc
    summary["reused"] = reused
    summary["timings"] = {name: round(sec - before.get(name, 0.0), 4)
                          for name, sec in pipe.timings.items() if sec > before.get(name, 0.0)}
    summary["seconds"] = time.perf_counter() - t0
    progress("done", 1.0)
    return summary, arrays


def _character_compute(pipe: Pipeline, spec: dict, arrays: dict[str, np.ndarray]) -> dict:
    """The compute job of a character (``phases`` / ``roots``): eigenvalues, and the nodal
    curves (arrays ``curve_vertices`` (v,3), ``curve_indices`` (concatenated polylines),
    ``curve_offsets`` (p+1,), ``curve_closed`` (p,)) or the real zero surface."""
    free = [float(x) for x in spec.get("phases") or []]
    roots = [int(x) for x in spec.get("roots") or []]
    q = Query.from_json(spec)
    res = pipe.character_section(free, roots, order=q.order, k=q.k, eigen=q.eigen)
    out: dict = {"holonomy": [], "class": "character",
                 "character": {"phases": free, "roots": roots, "phase_loops": pipe.phase_loops},
                 "eigenvalues": [float(x) for x in res.spectrum.eigenvalues],
                 "multiplicity": res.multiplicity}
    if res.note():
        out["notes"] = [_sentence(res.note())]
    if res.surface is not None:
        surf = res.surface
        out["section"] = "real"
        out["surface"] = jsonable(surface_report(surf))
        arrays.update(zero_surface_arrays(surf))
        return out
    out["section"] = "complex"
    out["nodal"] = jsonable(res.curves.summary())
    v, pieces, closed = res.curves.polylines()
    arrays["curve_vertices"] = np.asarray(v, dtype=np.float64).reshape(-1, 3)
    arrays["curve_indices"] = (np.concatenate(pieces) if pieces
                               else np.zeros(0)).astype(np.int64)
    arrays["curve_offsets"] = np.concatenate([[0], np.cumsum([len(p) for p in pieces])]
                                             ).astype(np.int64)
    arrays["curve_closed"] = np.asarray(closed, dtype=bool)
    return out


def _sentence(msg: str) -> str:
    msg = msg.strip().rstrip(".")
    return msg[:1].upper() + msg[1:] + "."


def error_message(exc: BaseException) -> dict:
    """``{"error": one sentence, "field", "value", "limit", "allowed", "template"}``: the
    neutral sentence and, where the error (or the one it wraps) carries them, what is wrong as
    data (:mod:`..errors`): a front end words ``template``'s ``$field`` with its own names."""
    data = next((d for e in (exc, exc.__cause__) if isinstance(e, Phrased) and (d := e.data())),
                {})
    return {"error": _sentence(str(exc) or type(exc).__name__), **jsonable(data)}


def emit_line(obj: dict, stream=None) -> None:
    stream = sys.stdout if stream is None else stream
    stream.write(dumps(obj) + "\n")
    stream.flush()


def write_result(out: Path, summary: dict, arrays: dict[str, np.ndarray]) -> None:
    """``out/result.npz`` then ``out/result.json``, each atomically (temp file, rename): a
    reader that sees result.json sees both complete."""
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / "result.npz") as tmp:
        np.savez(tmp, **arrays)
    with atomic_path(out / "result.json") as tmp:
        tmp.write_text(dumps(summary))


USAGE = ("usage: python -m flatbundle.core.app.child SPEC.json OUT_DIR | "
         "python -m flatbundle.core.app.child --serve WORKDIR")


def run_and_write(load_spec: Callable[[], dict], out: Path, emit: Callable[[dict], None],
                  sources=None) -> int:
    """One job of either mode: load the spec, run it (progress lines through ``emit``), write
    its results into ``out``, then emit ``{"done": true}`` or ``{"error": ...}``. Returns the
    one-shot exit code: 0, 2 (bad input) or 1 (a bug, traceback on stderr)."""
    try:
        spec = load_spec()
        summary, arrays = run_job(spec, progress=throttled(lambda s, f: emit(
            {"stage": s, "fraction": round(float(f), 4)})), sources=sources)
        write_result(out, summary, arrays)
    except OSError as exc:  # the spec cannot be read or the result not written
        emit({"error": _sentence(f"The job's files cannot be read or written here "
                                 f"({exc.strerror or exc})")})
        return 2
    except KeyError as exc:
        emit({"error": f"The job spec lacks the entry {exc}."})
        return 2
    except (JobError, MeshError, ValueError) as exc:
        emit(error_message(exc))
        return 2
    except (Exception, SystemExit) as exc:  # a bug (or a library's exit): traceback on
        # stderr, one line on stdout; the persistent child keeps serving
        traceback.print_exc()
        emit({"error": f"Internal error ({type(exc).__name__}: {exc})."})
        return 1
    emit({"done": True})
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m flatbundle.core.app.job SPEC.json OUT_DIR``: one job; see the module
    docstring (the persistent mode is :mod:`.child`)."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2 or argv[0] == "--serve":
        emit_line({"error": USAGE})
        return 2
    from ..atomic import output_problem

    out = Path(argv[1])
    problem = output_problem(out, folder=True)
    if problem:
        emit_line({"error": _sentence(f"The job's output folder cannot be written: {problem}")})
        return 2
    return run_and_write(lambda: json.loads(Path(argv[0]).read_text()), out, emit_line)


if __name__ == "__main__":
    raise SystemExit(main())
