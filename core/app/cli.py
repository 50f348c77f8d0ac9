"""Command line interface ``flatbundle`` (also ``python -m flatbundle.core``): parsing only.

Every command opens one :class:`.sources.Source` and asks one :class:`.pipeline.Pipeline`.
A class is chosen the same way everywhere: ``--flip A,B`` (loop names, as ``info`` lists them)
or ``--holonomy 1,0`` (one 0/1 entry per generator, in the order ``info`` lists them).
Subcommands and their ``--json`` keys are a public contract (DESIGN §6): keys are added, never
renamed or dropped. Bad input exits with code 2 and one line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

from ..errors import FIELDS
from ..mesh.tetmesh import MeshError
from ..meshing import DOMAINS
from ..meshing.resolution import ResolutionError
from ..progress import Cancelled
from .meshplan import MeshPlan
from .mpi_ranks import error_line, on_ranks
from .pipeline import Pipeline
from .query import Query
from .report import emit, spectrum_report, surface_report, topology_summary
from .source_spec import SourceSpec
from .sources import UsageError


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line (exit 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"flatbundle: error: {message} (see {self.prog} --help)\n")


def _ints(text: str | None, flag: str) -> list[int] | None:
    if text is None:
        return None
    if text.strip() in ("", "none"):
        return []
    try:
        return [int(x) for x in text.split(",")]
    except ValueError as exc:
        raise UsageError(f"{flag} takes comma-separated 0/1 values, got {text!r}") from exc


def _names(text: str | None) -> list[str] | None:
    return None if text is None else [x.strip() for x in text.split(",") if x.strip()]


def _numbers(text: str | None, kind: type, flag: str, empty: bool = False) -> list:
    """Comma-separated numbers of ``kind`` (floats finite); ``empty``: "" means none (else a
    usage error: an empty list is not a choice the user can mean, as for ``--holonomy``)."""
    if text is None or (empty and text.strip() == ""):
        return []
    if text.strip() == "":
        raise UsageError(f"{flag} takes comma-separated numbers, got an empty value")
    try:
        vals = [kind(x) for x in text.split(",")]
    except ValueError as exc:
        raise UsageError(f"{flag} takes comma-separated numbers, got {text!r}") from exc
    if kind is float and not all(abs(v) < float("inf") for v in vals):
        raise UsageError(f"{flag} must be finite numbers, got {text!r}")
    return vals


def _class(args: argparse.Namespace, pipe: Pipeline) -> tuple[int, ...]:
    return pipe.resolve(_ints(args.holonomy, "--holonomy"), _names(args.flip))


def _class_keys(pipe: Pipeline, h: tuple[int, ...]) -> dict:
    from .pipeline import flipped_loops

    return {"holonomy": list(h), "class": pipe.class_name(h),
            "flip": flipped_loops(pipe.basis, h), "generators": pipe.generator_names}


def _check_out(path: str | None, suffixes: tuple[str, ...] | None, flag: str = "--out") -> None:
    """Check an output path (its suffix, or with ``suffixes=None`` a folder) before any work
    is done."""
    from ..atomic import output_problem

    if not path:
        return
    if suffixes is not None and Path(path).suffix.lower() not in suffixes:
        raise UsageError(f"{flag} must end in {' or '.join(suffixes)}, not "
                         f"{Path(path).suffix or 'no suffix'!r}")
    problem = output_problem(path, folder=suffixes is None)
    if problem:
        raise UsageError(f"{flag} {path}: {problem}")


def _finite(text: str) -> float:
    """argparse type: a finite float (inf and nan are refused at the edge)."""
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, not {text!r}") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"must be a finite number, not {text!r}")
    return x


def _query(args: argparse.Namespace) -> Query:
    """The command's :class:`.query.Query`: its class flags, ``--order``, ``--k``, ``--eigen``
    and ``--crossings`` (those it has)."""
    return Query(holonomy=_ints(getattr(args, "holonomy", None), "--holonomy"),
                 flip=_names(getattr(args, "flip", None)), order=getattr(args, "order", None),
                 k=getattr(args, "k", None), eigen=getattr(args, "eigen", None),
                 crossings=getattr(args, "crossings", "resolve"))


def _plan(text: str) -> MeshPlan:
    """argparse type of ``--resolution``: the one parse of the user's resolution (a level, a
    glued count or ``adaptive``) into a :class:`.meshplan.MeshPlan`."""
    try:
        return MeshPlan.parse(text)
    except ResolutionError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _open(args: argparse.Namespace, arg: str) -> Any:
    """The command's source (:class:`.source_spec.SourceSpec`), opened; ``--resolution
    adaptive`` refines the mesh near the zero surface of the command's query."""
    if args.resolution.adaptive and (getattr(args, "phases", None) is not None
                                     or getattr(args, "roots", None) is not None):
        raise UsageError("--resolution adaptive refines near the zero surface of a real class "
                         "(--flip / --holonomy), not of a --phases / --roots character")
    return SourceSpec.from_args(arg, args.resolution, args.domain, args.margin, args.mesher,
                                args.tube_radius, _query(args)).open(
        solver=getattr(args, "solver", "auto"))


def _mesher_keys(src: Any) -> dict:
    info = src.domain.info
    return {k: info[k] for k in ("mesher", "mesher_reason") if k in info}


def cmd_info(args: argparse.Namespace) -> dict:
    src = _open(args, args.mesh)
    pipe = src.pipeline()
    out = topology_summary(pipe.mesh, pipe.topology, pipe.basis)
    out["seconds"] = round(pipe.timings.get("topology", 0.0), 4)
    out.update(_mesher_keys(src))
    return out


def _character_keys(pipe: Pipeline, free: list, roots: list) -> dict:
    return {"holonomy": [],
            "character": {"phases": free, "roots": roots, "phase_loops": pipe.phase_loops,
                          "torsion_orders": [int(d) for d in pipe.topology.torsion_orders]}}


def _character_args(args: argparse.Namespace) -> tuple[list, list]:
    if getattr(args, "cut", False) or args.holonomy is not None or args.flip is not None:
        raise UsageError("--phases / --roots choose a complex bundle: give them without --cut, "
                         "--flip or --holonomy")
    return _numbers(args.phases, float, "--phases"), _numbers(args.roots, int, "--roots")


#: the stage keys of the ``"timings"`` of ``spectrum``, ``surface`` and ``run`` (seconds; a
#: stage that did not run is absent)
STAGE_KEYS = ("load", "topology", "bundle", "assembly", "factorization", "eigensolve", "surface",
              "crossings")
#: the errors a command reports as one line (RuntimeError: a solver that did not converge)
REPORTED = (MeshError, UsageError, ValueError, OSError, RuntimeError)
#: how this front end names the core's settings (:data:`..errors.FIELDS`) in its error lines
FLAGS = {name: f"--{name}" for name in FIELDS}


def stage_timings(pipe: Pipeline, load_seconds: float) -> dict:
    """``{"load": …, <stage>: …}`` for the stages of :data:`STAGE_KEYS` that ran."""
    t = {"load": load_seconds, **pipe.timings}
    return {key: round(float(t[key]), 4) for key in STAGE_KEYS if t.get(key, 0.0) > 0.0}


def cmd_spectrum(args: argparse.Namespace) -> dict:
    _check_out(args.plot, (".png",), "--plot")
    t0 = time.perf_counter()
    src = _open(args, args.mesh)
    t_load = time.perf_counter() - t0
    pipe = src.pipeline(solver=args.solver, crossings=getattr(args, "crossings", "resolve"))
    if args.phases is not None or args.roots is not None:
        free, roots = _character_args(args)
        spec = pipe.character_spectrum(free, roots, args.order, args.k)
        out = {**spectrum_report(spec), **_character_keys(pipe, free, roots)}
    else:
        h = _class(args, pipe)
        spec = pipe.spectrum(h, args.order, args.k)
        out = {**spectrum_report(spec), **_class_keys(pipe, h)}
        if pipe.basis.n == 0:
            out["note"] = "H^1(M;Z2) = 0: only the trivial bundle exists"
    out["z2_generators"] = int(pipe.topology.n_z2)
    if args.plot:
        from .plots import spectrum_plot

        label = f"{src.name}, P{args.order}, {out.get('class') or 'character'}"
        out["plot"] = str(spectrum_plot({label: spec.eigenvalues}, args.plot,
                                        title=f"{src.name}: lowest eigenvalues"))
    out["seconds"] = round(time.perf_counter() - t0, 4)
    out["timings"] = stage_timings(pipe, t_load)
    return out


def cmd_surface(args: argparse.Namespace) -> dict:
    from ..mesh.surface_io import write_surface

    _check_out(args.out, (".ply", ".obj"))
    _check_out(args.cocycle_out, (".ply", ".obj"), "--cocycle-out")
    t0 = time.perf_counter()
    src = _open(args, args.mesh)
    t_load = time.perf_counter() - t0
    pipe = src.pipeline(solver=args.solver, crossings=getattr(args, "crossings", "resolve"))
    if args.cocycle_out and (args.phases is not None or args.roots is not None):
        raise UsageError("--cocycle-out writes a Z2 class's cocycle: give it without --phases "
                         "/ --roots")
    if args.phases is not None or args.roots is not None:
        out = _character_surface(args, pipe)
        out["timings"] = stage_timings(pipe, t_load)
        return out
    if args.cut:
        no_class = args.holonomy is None and args.flip is None
        h = pipe.generator_class(args.generator) if no_class else _class(args, pipe)
        surf, hc = pipe.cut(h, args.phi)
        out: dict[str, Any] = {"cut": True, "generator": int(args.generator),
                               "phi": float(args.phi), "harmonic_energy": hc.energy,
                               "harmonic_residual": hc.residual, **_class_keys(pipe, h)}
    else:
        h, q = _class(args, pipe), _query(args)
        surf = pipe.surface(h, q.order, q.k, q.eigen)
        out = {**spectrum_report(pipe.spectrum(h, q.order, q.k), q.eigen),
               **_class_keys(pipe, h)}
    out.update(surface_report(surf), **src.domain.info.get("adaptive", {}))
    if args.out:
        out["file"] = str(write_surface(args.out, surf))
    if args.cocycle_out:
        from .cocycle import write_cocycle

        out["cocycle"] = write_cocycle(args.cocycle_out, pipe.mesh, pipe.bundle(h).phase)
    out["timings"] = stage_timings(pipe, t_load)
    return out


def _character_surface(args: argparse.Namespace, pipe: Pipeline) -> dict:
    """``surface --phases/--roots``: nodal curves of a complex section (the zero surface where
    the character is real, e.g. phase ½)."""
    from ..mesh.surface_io import write_curves, write_surface

    free, roots = _character_args(args)
    q = _query(args)
    res = pipe.character_section(free, roots, q.order, q.k, q.eigen)
    out: dict[str, Any] = {**spectrum_report(res.spectrum, args.eigen),
                           **_character_keys(pipe, free, roots),
                           "multiplicity": res.multiplicity, "degenerate": res.degenerate}
    if res.note():
        out["note"] = res.note()
    if res.surface is not None:
        out["section"] = "real"
        out.update(surface_report(res.surface))
        if args.out:
            out["file"] = str(write_surface(args.out, res.surface))
        return out
    out["section"] = "complex"
    out.update(res.curves.summary())
    if args.out:
        v, pieces, closed = res.curves.polylines()
        out["file"] = str(write_curves(args.out, v, pieces, closed))
    return out


def cmd_sweep(args: argparse.Namespace) -> dict:
    from .sweep import phase_sweep, plot_sweep

    _check_out(args.out, None)
    _check_out(args.plot, (".png",), "--plot")
    rng = _numbers(args.phase_range, float, "--phase-range")
    if len(rng) != 2:
        raise UsageError(f"--phase-range takes two numbers a,b, got {args.phase_range!r}")
    t0 = time.perf_counter()
    src = _open(args, args.mesh)
    pipe = src.pipeline(solver=args.solver, crossings=getattr(args, "crossings", "resolve"))
    out = phase_sweep(pipe, rng[0], rng[1], args.steps, args.generator,
                      _numbers(args.phases, float, "--phases"),
                      _numbers(args.roots, int, "--roots"), args.order, args.k, args.eigen,
                      Path(args.out) if args.out else None)
    if args.plot:
        out["plot"] = str(plot_sweep(out, args.plot, title=f"{src.name}: λ{args.eigen}(θ)"))
    out["seconds"] = round(time.perf_counter() - t0, 4)
    if not args.json:
        out.pop("steps")
    return out


def cmd_presets(args: argparse.Namespace) -> dict:
    from ..manifolds.catalog import GLUED
    from .presets import list_presets

    rows = {p.name: p.description for p in list_presets()}
    for name, desc in GLUED.items():
        rows.setdefault(name, desc)
    if not args.json:
        width = max(len(n) for n in rows) if rows else 0
        for name, desc in rows.items():
            print(f"{name:<{width}}  {desc}")
        return {}
    return {"presets": [{"name": n, "description": d} for n, d in rows.items()]}


def cmd_mesh(args: argparse.Namespace) -> dict:
    _check_out(args.out, (".npz", ".vtu", ".msh", ".mesh"))
    t0 = time.perf_counter()
    src = _open(args, args.name)
    seconds = time.perf_counter() - t0
    pipe = src.pipeline()
    out = topology_summary(pipe.mesh, pipe.topology, pipe.basis)
    path = src.save(args.out)
    out.update({"file": str(path), "mesh_seconds": round(seconds, 3), "mesher": "none"})
    out.update(_mesher_keys(src))
    return out


def cmd_cache(args: argparse.Namespace) -> dict:
    from ..meshing.cache import cache_stats, clear_cache

    out: dict[str, Any] = {}
    if args.clear:
        done = clear_cache()
        out.update({"removed": done["removed"], "removed_bytes": done["bytes"]})
    return {**cache_stats(), **out}


def cmd_run(args: argparse.Namespace) -> dict:
    from .run import OUTPUT_FILES, run_source

    _check_out(args.out, None)
    for name in OUTPUT_FILES.values():
        _check_out(str(Path(args.out) / name), (Path(name).suffix,))
    return run_source(args.preset, Path(args.out), resolution=args.resolution,
                      order=args.order, k=args.k, eigen=args.eigen,
                      holonomy=_ints(args.holonomy, "--holonomy"), flip=_names(args.flip),
                      solver=args.solver, domain=args.domain, margin=args.margin,
                      mesher=args.mesher, tube_radius=args.tube_radius,
                      write=not getattr(args, "no_write", False), crossings=args.crossings)


def build_parser() -> argparse.ArgumentParser:
    from .pipeline import CROSSINGS

    p = _Parser(prog="flatbundle",
                description="Laplacians on flat line bundles over 3-manifolds: topology, "
                            "spectra and spanning surfaces from tetrahedral meshes.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def common(sp: argparse.ArgumentParser, mesh_arg: str = "mesh") -> None:
        sp.add_argument(mesh_arg, help="mesh file (.vtu .msh .mesh .npz), surface file (.obj "
                        ".stl .ply .off, see --domain), knot/link polyline file (.txt .xyz: "
                        "x y z per line, a blank line between components), preset or glued "
                        "name")
        sp.add_argument("--resolution", default=MeshPlan(), type=_plan,
                        help="mesh resolution for presets and surface files (coarse, preview, "
                             "default, fine; a number: a glued manifold's cells or subdivision; "
                             "adaptive: refined near the zero surface by gmsh, for link presets, "
                             "curve files and surface files)")
        sp.add_argument("--domain", default=None, choices=DOMAINS,
                        help="surface files: the solid it bounds (default), or its complement "
                             "in a box or a ball; curve files: box (default) or ball")
        sp.add_argument("--margin", type=_finite, default=None,
                        help="surface files, --domain box|ball: the gap around the surface, "
                             "as a fraction of its size (default 0.25); curve files too")
        sp.add_argument("--mesher", default=None, choices=("auto", "gmsh", "tetwild"),
                        help="surface files: auto (gmsh for clean surfaces, fTetWild as the "
                             "fallback), gmsh or tetwild")
        sp.add_argument("--tube-radius", type=_finite, default=None,
                        help="curve files: the tube radius (default 3 %% of the curve's "
                             "bounding-box diagonal)")
        sp.add_argument("--json", action="store_true", help="print one JSON object")
        sp.add_argument("--verbose", action="store_true",
                        help="errors also name the triangles, edges or vertices involved")

    def class_opts(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("--flip", default=None,
                        help="the class by loop names it flips around, e.g. A,B (see info)")
        sp.add_argument("--holonomy", default=None,
                        help="the class as 0/1 per generator, in info's order (default: the "
                             "preset's class; otherwise a flip around every generator)")

    def solve_opts(sp: argparse.ArgumentParser) -> None:
        class_opts(sp)
        sp.add_argument("--order", type=int, choices=(1, 2), default=1,
                        help="finite element order (1 linear, 2 quadratic)")
        sp.add_argument("--k", type=_positive, default=10,
                        help="number of eigenpairs (every copy of the last one is included)")
        sp.add_argument("--solver", default="auto",
                        help="auto (CHOLMOD shift-invert; lobpcg-p1 for P2 above 50k DOFs, "
                             "k <= 10), superlu-nd, lobpcg-p1 (P2: LOBPCG, P1 coarse space; ~4x "
                             "less memory than the P2 factor), lobpcg-amg (pyamg), slepc / "
                             "slepc-iterative (PETSc/SLEPc under mpirun, .venv-mpi)")
        sp.add_argument("--crossings", default="resolve", choices=CROSSINGS,
                        help="resolve (default): where the zero set nearly crosses itself, "
                             "decide each near-crossing one way (the raw zero set's topology "
                             "there changes with the mesh; JSON 'crossings' says what was "
                             "done); raw: the plain zero set")

    sp = sub.add_parser("info", help="topology: Betti numbers, H_1 with torsion, Z2 classes")
    common(sp)
    sp.set_defaults(func=cmd_info)

    def character_opts(sp: argparse.ArgumentParser, phases: str = "") -> None:
        sp.add_argument("--phases", default=None,
                        help=phases or "complex bundle: U(1) phase in turns per free generator "
                        "of H_1 (the holonomy around each named loop, as info lists them)")
        sp.add_argument("--roots", default=None,
                        help="complex bundle: k_i per torsion summand Z_d (holonomy "
                             "e^{2πik/d})")

    sp = sub.add_parser("spectrum", help="lowest eigenvalues of the bundle Laplacian")
    common(sp)
    solve_opts(sp)
    character_opts(sp)
    sp.add_argument("--plot", default=None,
                    help="write a PNG of the eigenvalues against their index (matplotlib)")
    sp.set_defaults(func=cmd_spectrum)

    sp = sub.add_parser("surface", help="zero surface of an eigenfunction and its topology")
    common(sp)
    solve_opts(sp)
    sp.add_argument("--eigen", type=int, default=0, help="eigenfunction index (0 = lowest)")
    sp.add_argument("--out", default=None,
                    help="write the surface (.ply or .obj); with --phases / --roots the nodal "
                         "curves (.obj l lines or .ply edges)")
    character_opts(sp)
    sp.add_argument("--cut", action="store_true",
                    help="write the harmonic cut {u = phi mod 1} of the class (paper §10.3) "
                         "instead of an eigenfunction's zero set")
    sp.add_argument("--phi", type=_finite, default=0.0, help="level of the cut, mod 1")
    sp.add_argument("--generator", type=int, default=0,
                    help="--cut without a class: the class of this generator (0-based, info's "
                         "order)")
    sp.add_argument("--cocycle-out", default=None, metavar="FILE",
                    help="also write the dual one-form (.ply/.obj): the triangles on which the "
                         "class's cocycle is nonzero (paper Fig. 5)")
    sp.set_defaults(func=cmd_surface)

    sp = sub.add_parser("sweep", help="λ(θ) and the zero set along a family of U(1) phases")
    common(sp)
    sp.add_argument("--phase-range", default="0,0.5",
                    help="first and last phase θ (turns) of the swept generator, e.g. 0,0.5")
    sp.add_argument("--steps", type=_positive, default=11, help="number of phases")
    sp.add_argument("--generator", type=int, default=0,
                    help="which free generator's phase is swept (0-based)")
    character_opts(sp, "the other free generators' phases (default 0); the swept one is "
                       "ignored")
    sp.add_argument("--order", type=int, choices=(1, 2), default=1,
                    help="finite element order (1 linear, 2 quadratic)")
    sp.add_argument("--k", type=_positive, default=4, help="number of eigenpairs per step")
    sp.add_argument("--eigen", type=int, default=0, help="eigenfunction index (0 = lowest)")
    sp.add_argument("--solver", default="auto", help="eigensolver (as for spectrum)")
    sp.add_argument("--out", default=None,
                    help="folder for each step's zero set (nodal curves .obj, surfaces .ply)")
    sp.add_argument("--plot", default=None, help="write a PNG of λ(θ) and the nodal length")
    sp.set_defaults(func=cmd_sweep)

    sp = sub.add_parser("presets", help="list the built-in domains and presets")
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=cmd_presets)

    sp = sub.add_parser("mesh", help="mesh a preset, glued manifold or surface file and print "
                                     "its info")
    common(sp, "name")
    sp.add_argument("--out", required=True, help="output mesh (.npz keeps gluing; .vtu, .msh)")
    sp.set_defaults(func=cmd_mesh)

    sp = sub.add_parser("cache", help="the mesh cache: its folder and size; --clear empties it")
    sp.add_argument("--clear", action="store_true", help="remove every cached mesh")
    sp.add_argument("--json", action="store_true", help="print one JSON object")
    sp.set_defaults(func=cmd_cache)

    sp = sub.add_parser("run", help="whole pipeline: mesh, report.json, surface.ply, mesh.npz")
    common(sp, "preset")
    solve_opts(sp)
    sp.add_argument("--eigen", type=int, default=None, help="eigenfunction index")
    sp.add_argument("--out", required=True, help="output folder")
    sp.set_defaults(func=cmd_run)
    return p


def _positive(text: str) -> int:
    try:
        k = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, not {text!r}") from None
    if k < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, not {k}")
    return k


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # usage errors (one line, code 2) and --help (code 0)
        return int(exc.code or 0)
    if str(getattr(args, "solver", "")).startswith("slepc"):  # maybe one of several MPI ranks
        return on_ranks(args, lambda: _serve(args), (*REPORTED, MemoryError), FLAGS)
    return _serve(args)


def _serve(args: argparse.Namespace) -> int:
    """Run the parsed command: print its result, or one error line (exit 2)."""
    try:
        out = args.func(args)
        if out:
            emit(out, args.json)
            sys.stdout.flush()
    except BrokenPipeError:  # `flatbundle ... | head`: the reader is gone, nothing to say
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except REPORTED as exc:
        if isinstance(exc, Cancelled):
            print("flatbundle: cancelled", file=sys.stderr)
            return 130
        msg = error_line(exc, FLAGS)
        detail = getattr(exc, "detail", "") or getattr(exc.__cause__, "detail", "")
        if detail and getattr(args, "verbose", False):
            msg += f" [{detail}]"
        elif detail and hasattr(args, "verbose"):
            msg += " (--verbose names them)"
        print(f"flatbundle: error: {msg}", file=sys.stderr)
        return 2
    except MemoryError:
        print("flatbundle: error: out of memory: use a coarser mesh (--resolution) or order 1",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("flatbundle: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
