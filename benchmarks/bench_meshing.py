"""fTetWild settings on the trefoil complement (preset `trefoil`): seconds, tets, quality and
the first eigenvalue of the nontrivial real bundle (P1) when the spectrum module is present.

Run: ``OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_meshing.py [--threads 2] [--quick]
[--preset trefoil] [--levels]``. Meshing is not cached here. ``--levels`` times the named
resolutions (coarse, preview, default, fine) instead of the settings grid.
``--presets [--resolutions coarse,preview]`` prints the per-preset table (every preset at each
resolution: seconds, tets, minimum dihedral angle, radius ratio, remeshing retries).
``--compare [names] [--resolutions coarse,preview,default]`` meshes each preset with gmsh and
with fTetWild at each resolution and prints seconds, tets, minimum dihedral angle and λ1.
``--surfaces [8k text 50k] [--resolutions preview,default]`` (issue 10): a smooth genus-4
model (four fused tori, gmsh's OCC surface mesh) of ~8k and of ~50k triangles, meshed as a
solid, and the Blender text object "flat" (tests/fixtures/surfaces/flat-text.obj) in a box,
by the fast path (gmsh from the surface), by fTetWild and, when the PyPI ``tetgen`` is
installed, by TetGen
(``pq1.5/10YQ``); prints seconds, tets, quality, λ0 of the class flipping around every
handle, that zero surface's Euler characteristic and components, the end-to-end seconds
(mesh + topology + spectrum + surface) and the ratio of each mesher's seconds to fTetWild's.
A knot drawn as a Blender curve, end to end in the add-on: ``benchmarks/bench_curve_knot.py``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from flatbundle.core.app import presets as ps
from flatbundle.core.mesh.quality import mesh_quality
from flatbundle.core.meshing import domains as dm
from flatbundle.core.meshing import knots as kn
from flatbundle.core.meshing.resolution import Resolution

GRID = [  # (edge_length_fac, num_opt_iter, stop_energy)
    (0.05, 2, 10.0), (0.05, 5, 20.0), (0.05, 20, 10.0), (0.05, 80, 10.0),
    (0.035, 2, 10.0), (0.035, 5, 20.0), (0.035, 20, 10.0),
    (0.025, 5, 20.0),
]
QUICK = [(0.05, 2, 10.0), (0.05, 5, 20.0), (0.035, 5, 20.0)]


def first_eigenvalue(mesh, domain=None) -> float | None:
    """λ1 of the Z2 bundle flipping around every generator (P1), or None if the pipeline is
    not available."""
    try:
        from flatbundle.core.app.pipeline import Pipeline
    except ImportError:
        return None
    pipe = Pipeline(domain if domain is not None else mesh)  # classes named by meridians
    return float(pipe.spectrum([1] * pipe.topology.n_z2, 1, 4).eigenvalues[0])


def preset_table(resolutions: list[str], threads: int, names: list[str] | None) -> None:
    """Every preset (or ``names``) at each resolution, uncached."""
    print(f"{'preset':24s} {'res':8s} {'sec':>6s} {'tets':>7s} {'mindih':>7s} {'rr_min':>7s} "
          f"{'rr_mean':>7s} {'volerr':>8s} retries", flush=True)
    for p in ps.list_presets():
        if names and p.name not in names:
            continue
        for res in resolutions:
            t0 = time.perf_counter()
            try:
                d = ps.build_preset_domain(p, resolution=Resolution.parse(res), use_cache=False,
                                           num_threads=threads)
            except Exception as exc:  # report and continue
                print(f"{p.name:24s} {res:8s} failed after {time.perf_counter() - t0:.1f}s: "
                      f"{exc}", flush=True)
                continue
            sec = time.perf_counter() - t0
            q = mesh_quality(d.mesh)
            s = d.summary()
            print(f"{p.name:24s} {res:8s} {sec:6.1f} {d.mesh.n_tets:7d} "
                  f"{q['min_dihedral_deg']:7.2f} {q['radius_ratio_min']:7.4f} "
                  f"{q['radius_ratio_mean']:7.3f} {s['volume_rel_error']:8.1e} "
                  f"{len(d.info.get('retries', []))}", flush=True)


def compare_table(resolutions: list[str], threads: int, names: list[str] | None,
                  eigen: bool = True) -> None:
    """gmsh vs fTetWild per preset and resolution (uncached): seconds, tets, min dihedral, λ1."""
    names = names or ["trefoil", "trefoil-elongated", "hopf-link", "solid-torus"]
    print(f"{'preset':20s} {'res':8s} {'mesher':8s} {'sec':>6s} {'tets':>7s} {'mindih':>7s} "
          f"{'rr_min':>7s} {'volerr':>8s} {'lambda1':>9s}", flush=True)
    for name in names:
        p = ps.load_preset(name)
        for res in resolutions:
            for mesher in ("gmsh", "tetwild"):
                try:
                    d = ps.build_preset_domain(p, resolution=Resolution.parse(res), use_cache=False,
                                               num_threads=threads, mesher=mesher)
                except Exception as exc:  # report and continue
                    print(f"{name:20s} {res:8s} {mesher:8s} failed: {exc}", flush=True)
                    continue
                q = mesh_quality(d.mesh)
                lam = first_eigenvalue(d.mesh, d) if eigen else None
                lam_s = f"{lam:9.5f}" if lam is not None else f"{'-':>9s}"
                print(f"{name:20s} {res:8s} {mesher:8s} {d.info['seconds']:6.2f} "
                      f"{d.mesh.n_tets:7d} {q['min_dihedral_deg']:7.2f} "
                      f"{q['radius_ratio_min']:7.4f} {d.summary()['volume_rel_error']:8.1e} "
                      f"{lam_s}", flush=True)


def genus_chain(genus: int, size: float) -> tuple[np.ndarray, np.ndarray]:
    """A smooth closed genus-``genus`` surface: ``genus`` fused tori in a row (OpenCASCADE in
    gmsh), triangulated with edges about ``size``."""
    from flatbundle.core.meshing.gmsh_bridge import _session

    with _session(1) as gmsh:
        gmsh.model.add("chain")
        tori = [(3, gmsh.model.occ.addTorus(1.6 * k, 0, 0, 1.0, 0.35)) for k in range(genus)]
        gmsh.model.occ.fuse(tori[:1], tori[1:])
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", size)
        gmsh.option.setNumber("Mesh.MeshSizeMin", size)
        gmsh.model.mesh.generate(2)
        tags, xyz, _ = gmsh.model.mesh.getNodes()
        _, nodes = gmsh.model.mesh.getElementsByType(2)
    idx = np.zeros(int(tags.max()) + 1, np.int64)
    idx[tags.astype(np.int64)] = np.arange(len(tags))
    V, F = xyz.reshape(-1, 3), idx[nodes.astype(np.int64)].reshape(-1, 3)
    used = np.unique(F)
    re = -np.ones(len(V), np.int64)
    re[used] = np.arange(len(used))
    return V[used], re[F]


def chain_cores(genus: int, n: int = 96) -> list[np.ndarray]:
    """The core circle of each torus of :func:`genus_chain`: loops around the handles, so the
    class "flip around every core" is the same class on every mesh."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return [np.stack([1.6 * k + np.cos(t), np.sin(t), 0 * t], 1) for k in range(genus)]


def _tetgen(V, F, res: str):
    """TetGen (PyPI ``tetgen``, AGPL-3.0; benchmark only) as a Domain, or None if missing."""
    try:
        import tetgen
    except ImportError:
        return None
    from flatbundle.core.mesh.domain import Domain
    from flatbundle.core.meshing.surfaces import check_input_surface

    vol = check_input_surface(V, F, "surface")
    h = Resolution.parse(res).gmsh_size(V)
    pts, tets = tetgen.TetGen(V, F if vol > 0 else F[:, [0, 2, 1]]).tetrahedralize(
        switches=f"pq1.5/10Ya{h ** 3 / 6 * 2 ** 0.5:.6g}Q")[:2]
    mesh = dm.validate_domain_mesh(pts, tets, 1, abs(vol))
    return Domain(mesh=mesh, kind="solid", surfaces=[(V, F)], loops=chain_cores(4),
                  component_names=list("ABCD"), expected_volume=abs(vol))


#: tests/fixtures/make_text.py: the text "flat" from Blender, extruded, merged by distance
TEXT_OBJ = Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "surfaces" / \
    "flat-text.obj"


def surface_models(which: list[str]):
    """(label, V, F, domain, loops) of the --surfaces models: the genus-4 chain at ~8k and
    ~50k triangles (solids, loops around the handles) and the Blender text object (its
    complement in a box: the letters are four pieces)."""
    from flatbundle.core.mesh.surface_files import read_surface_file

    for name in which:
        if name == "text":
            V, F = read_surface_file(TEXT_OBJ)
            yield f"text-{len(F)}", V, F, "box", ()
        else:
            V, F = genus_chain(4, {"8k": 0.12, "50k": 0.048}[name])
            yield f"g4-{len(F) // 1000}k", V, F, "solid", chain_cores(4)


def surface_table(resolutions: list[str], threads: int,
                  models: list[str] = ("8k", "text", "50k")) -> None:
    """The fast path vs fTetWild (and TetGen) on smooth genus-4 solids and a Blender text
    object in a box (issue 10); ``models`` among 8k, text, 50k."""
    from flatbundle.core.app.pipeline import Pipeline
    from flatbundle.core.meshing.user_surfaces import surface_domain

    print(f"{'model':14s} {'res':8s} {'mesher':8s} {'mesh_s':>7s} {'ratio':>6s} {'tets':>7s} "
          f"{'mindih':>7s} {'rr_min':>7s} {'rr_mean':>7s} {'lambda0':>9s} {'chi':>4s} "
          f"{'comp':>4s} {'e2e_s':>6s}", flush=True)
    for label, V, F, domain, loops in surface_models(list(models)):
        for res in resolutions:
            ref = None
            for mesher in ("tetwild", "gmsh", "tetgen"):
                t0 = time.perf_counter()
                try:
                    if mesher == "tetgen":
                        d = _tetgen(V, F, res) if domain == "solid" else None
                        if d is None:
                            continue
                    else:
                        d = surface_domain(V, F, domain, resolution=Resolution.parse(res),
                                           mesher=mesher, use_cache=False, name=label, loops=loops,
                                           component_names="ABCD"[:len(loops)])
                except Exception as exc:  # report and continue
                    print(f"{label:14s} {res:8s} {mesher:8s} failed: {exc}", flush=True)
                    continue
                sec = time.perf_counter() - t0
                ref = sec if mesher == "tetwild" else ref
                pipe = Pipeline(d)
                h = [1] * pipe.basis.n
                lam = float(pipe.spectrum(h, 1, 4).eigenvalues[0])
                topo = pipe.surface(h, 1, 4, 0).topology()
                e2e = time.perf_counter() - t0
                q = mesh_quality(d.mesh)
                ratio = f"{sec / ref:6.2f}" if ref else f"{'-':>6s}"
                print(f"{label:14s} {res:8s} {mesher:8s} {sec:7.2f} {ratio} {d.mesh.n_tets:7d} "
                      f"{q['min_dihedral_deg']:7.2f} {q['radius_ratio_min']:7.4f} "
                      f"{q['radius_ratio_mean']:7.3f} {lam:9.5f} "
                      f"{topo['euler_characteristic']:4d} {topo['components']:4d} {e2e:6.2f}",
                      flush=True)


def surface_of(preset: ps.Preset) -> tuple[np.ndarray, np.ndarray]:
    d = preset.domain
    cs = ps.preset_curves(d)
    tubes = [kn.tube_surface(c, d["tube_radius"], d.get("segments", 12)) for c in cs]
    return tubes


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="trefoil")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--levels", action="store_true")
    ap.add_argument("--no-eigen", action="store_true")
    ap.add_argument("--presets", nargs="*", default=None,
                    help="per-preset table (all presets, or the ones named)")
    ap.add_argument("--resolutions", default="coarse,preview")
    ap.add_argument("--compare", nargs="*", default=None,
                    help="gmsh vs fTetWild table (trefoil, trefoil-elongated, hopf-link, "
                         "solid-torus, or the ones named)")
    ap.add_argument("--surfaces", nargs="*", default=None,
                    help="fast path vs fTetWild on smooth genus-4 solids and a Blender text "
                         "object (issue 10): the models among 8k, text, 50k (default 8k text)")
    a = ap.parse_args()
    if a.surfaces is not None:
        surface_table(a.resolutions.split(","), a.threads, a.surfaces or ["8k", "text"])
        return
    if a.compare is not None:
        compare_table(a.resolutions.split(","), a.threads, a.compare, not a.no_eigen)
        return
    if a.presets is not None:
        preset_table(a.resolutions.split(","), a.threads, a.presets)
        return
    p = ps.load_preset(a.preset)
    print(f"preset {p.name}, {a.threads} fTetWild threads")
    hdr = (f"{'setting':28s} {'sec':>6s} {'tets':>7s} {'mindih':>7s} {'rr_min':>7s} "
           f"{'rr_mean':>7s} {'rr<0.1':>6s} {'volerr':>8s} {'lambda1':>9s}")
    print(hdr)
    if a.levels:
        rows = [(lvl, None) for lvl in dm.RESOLUTIONS]
    else:
        rows = [(None, g) for g in (QUICK if a.quick else GRID)]
    for lvl, g in rows:
        if lvl is not None:
            label = lvl
            t0 = time.perf_counter()
            d = ps.build_preset_domain(p, resolution=Resolution.parse(lvl), use_cache=False,
                                       num_threads=a.threads, mesher="tetwild")
        else:
            fac, it, se = g
            label = f"fac={fac} iter={it} E={se:g}"
            params = {"edge_length_fac": fac * p.mesh_scale, "optimize": True,
                      "num_opt_iter": it, "stop_energy": se, "num_threads": a.threads}
            t0 = time.perf_counter()
            try:
                d = dm.link_complement(ps.preset_curves(p.domain), p.domain["tube_radius"],
                                       p.domain.get("segments", 12),
                                       container=p.domain.get("container", "box"),
                                       resolution=Resolution.parse(params), use_cache=False,
                                       mesher="tetwild",
                                       **{k: p.domain[k] for k in ("margin", "margin_abs")
                                          if k in p.domain})
            except Exception as exc:  # report and continue the grid
                print(f"{label:28s} failed: {exc}")
                continue
        sec = time.perf_counter() - t0
        q = mesh_quality(d.mesh)
        s = d.summary()
        lam = None if a.no_eigen else first_eigenvalue(d.mesh)
        lam_s = f"{lam:9.5f}" if lam is not None else f"{'-':>9s}"
        print(f"{label:28s} {sec:6.1f} {d.mesh.n_tets:7d} {q['min_dihedral_deg']:7.2f} "
              f"{q['radius_ratio_min']:7.4f} {q['radius_ratio_mean']:7.3f} "
              f"{q['n_radius_ratio_below_0.1']:6d} {s['volume_rel_error']:8.1e} {lam_s}",
              flush=True)


if __name__ == "__main__":
    main()
