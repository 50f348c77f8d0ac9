"""Every path that writes a zero surface writes the surface its report describes (issue 21).

The paths: CLI ``surface --out X.ply --json``, CLI ``run --out DIR --json``, the job protocol
as the add-on's child runs it (``result.json`` + ``result.npz``), and the add-on's Blender
mesh. Each written surface is read back here on its own terms (the file's bytes, the npz's
arrays, the Blender mesh's vertices and polygons) and checked against its report:

* its vertex and triangle counts and its area equal the report's ``vertices``, ``triangles``
  and ``area`` (every written vertex is used);
* off glued manifolds, its own topology (χ = V − E + F, boundary loops, components,
  orientability of its connectivity) equals the report's; on a glued manifold the file is cut
  along the fundamental domain's faces by design, so only counts and area are compared;
* every boundary vertex lies on ∂M: its distance to the tet mesh's boundary triangles (faces
  of one tet, found here from the tets) is at most 1e-9 × the size (float32 round-off for the
  Blender mesh, which stores float32);
* no triangle is degenerate (a repeated vertex or zero area).

Nothing here reuses the zero set's code: distances, areas and topology are recomputed.
"""

from __future__ import annotations

import ast
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

FIXTURES = Path(__file__).parent / "fixtures"
#: (argument, extra CLI options): the solid torus, a box minus a solid torus (the unknot's
#: complement), a knot preset at coarse, a surface file (the solid it bounds), more fixtures
INPUTS = {
    "solid-torus": (str(FIXTURES / "solid-torus.npz"), []),
    "box-minus-torus": (str(FIXTURES / "unknot.npz"), []),
    "trefoil-preset": ("trefoil", ["--resolution", "coarse"]),
    "torus-stl": (str(FIXTURES / "surfaces" / "torus.stl"), ["--resolution", "coarse"]),
    # the sliver merge used to pull boundary vertices 2e-4 × size off ∂M on these two
    "unknot-outer": (str(FIXTURES / "unknot-outer.npz"), []),
    "double-torus-cube": (str(FIXTURES / "double-torus-cube.npz"), []),
}
TOPOLOGY = ("euler_characteristic", "boundary_loops", "components", "orientable")


# ---------------------------------------------------------------- independent geometry
def _boundary_triangles(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """(b,3,3) corners of the faces that belong to exactly one tet."""
    faces = np.sort(np.concatenate([tets[:, [1, 2, 3]], tets[:, [0, 2, 3]],
                                    tets[:, [0, 1, 3]], tets[:, [0, 1, 2]]]), axis=1)
    u, cnt = np.unique(faces, axis=0, return_counts=True)
    return points[u[cnt == 1]]


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.einsum("...i,...i", p - a, ab) / np.einsum("...i,...i", ab, ab)
    return np.linalg.norm(p - (a + np.clip(t, 0.0, 1.0)[..., None] * ab), axis=-1)


def distance_to_triangles(P: np.ndarray, T: np.ndarray, chunk: int = 64) -> np.ndarray:
    """(n,) distance of each point to the nearest of the triangles T (t,3,3): the plane's when
    the projection falls inside, else the nearest edge's."""
    A, B, C = T[:, 0], T[:, 1], T[:, 2]
    n = np.cross(B - A, C - A)
    n /= np.linalg.norm(n, axis=1)[:, None]
    out = np.empty(len(P))
    for i in range(0, len(P), chunk):
        p = P[i:i + chunk, None, :]
        h = np.einsum("pti,ti->pt", p - A, n)
        q = p - h[..., None] * n
        inside = np.ones(h.shape, dtype=bool)
        for X, Y in ((A, B), (B, C), (C, A)):
            inside &= np.einsum("pti,ti->pt", np.cross(Y - X, q - X), n) >= 0
        edge = np.minimum(np.minimum(_segment_distance(p, A, B), _segment_distance(p, B, C)),
                          _segment_distance(p, C, A))
        out[i:i + chunk] = np.where(inside, np.abs(h), edge).min(1)
    return out


def own_topology(V: np.ndarray, F: np.ndarray) -> dict:
    """Counts, area and topology of a triangle surface from its own connectivity."""
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])  # half-edge 3 t + c order
    e = e.reshape(3, -1, 2).transpose(1, 0, 2).reshape(-1, 2)
    _, eid, cnt = np.unique(np.sort(e, 1), axis=0, return_inverse=True, return_counts=True)
    eid = eid.ravel()
    f = len(F)
    tri = np.arange(3 * f) // 3
    order = np.argsort(eid, kind="stable")
    pair = np.flatnonzero(cnt == 2)
    h1 = order[np.searchsorted(eid[order], pair)]
    h2 = order[np.searchsorted(eid[order], pair) + 1]
    t1, t2 = tri[h1], tri[h2]
    _, comp = connected_components(coo_matrix((np.ones(pair.size), (t1, t2)), shape=(f, f)))
    same = e[h1, 0] == e[h2, 0]  # traversed the same way: the double cover's sheets swap
    a = np.r_[t1, t1 + f]
    b = np.r_[np.where(same, t2 + f, t2), np.where(same, t2, t2 + f)]
    ncover, _ = connected_components(coo_matrix((np.ones(a.size), (a, b)), shape=(2 * f,) * 2))
    bedges = np.unique(np.sort(e[cnt[eid] == 1], 1), axis=0)
    loops = 0
    if len(bedges):
        bv, binv = np.unique(bedges, return_inverse=True)
        binv = binv.reshape(-1, 2)
        loops, _ = connected_components(coo_matrix(
            (np.ones(len(binv)), (binv[:, 0], binv[:, 1])), shape=(bv.size, bv.size)))
    ncomp = int(comp.max()) + 1
    area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]),
                                axis=1)
    return {"vertices": len(V), "used": len(np.unique(F)), "triangles": f, "area": area.sum(),
            "min_area": area.min(), "repeated": int(((F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2])
                                                     | (F[:, 0] == F[:, 2])).sum()),
            "euler_characteristic": len(np.unique(F)) - len(cnt) + f,
            "boundary_loops": int(loops), "components": ncomp,
            "orientable": ncover == 2 * ncomp, "boundary_vertices": np.unique(bedges)}


def read_ply(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A binary little-endian PLY of x, y, z (float or double) and triangle lists, parsed
    from its header here."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    head = data[:end].decode("ascii").split("\n")
    assert "format binary_little_endian 1.0" in head
    nv = next(int(h.split()[2]) for h in head if h.startswith("element vertex"))
    nf = next(int(h.split()[2]) for h in head if h.startswith("element face"))
    kinds = [h.split()[1] for h in head if h.startswith("property") and "list" not in h]
    assert kinds in (["float"] * 3, ["double"] * 3)
    dt = "<f8" if kinds[0] == "double" else "<f4"
    V = np.frombuffer(data, dtype=dt, count=3 * nv, offset=end).reshape(-1, 3)
    rec = np.dtype([("n", "u1"), ("v", "<i4", (3,))])
    faces = np.frombuffer(data, dtype=rec, count=nf, offset=end + 3 * np.dtype(dt).itemsize * nv)
    assert (faces["n"] == 3).all() and end + 3 * np.dtype(dt).itemsize * nv + 13 * nf == len(data)
    return V.astype(np.float64), faces["v"].astype(np.int64)


# ---------------------------------------------------------------- the domains' ∂M
@pytest.fixture(scope="module")
def boundaries() -> dict:
    """Per input: (the boundary triangles of its tet mesh, its size, glued?)."""
    from flatbundle.core.app.source_spec import open_source

    out = {}
    for name, (arg, extra) in INPUTS.items():
        mesh = open_source(arg, "coarse" if extra else None).domain.mesh
        T = _boundary_triangles(np.asarray(mesh.points), np.asarray(mesh.tets))
        out[name] = (T, float(np.ptp(np.asarray(mesh.points), axis=0).max()), mesh.glued)
    return out


def check(V: np.ndarray, F: np.ndarray, report: dict, boundary, rel: float = 1e-9,
          area_rtol: float = 1e-12) -> dict:
    """The invariants of the module doc for one written surface and its report."""
    T, size, glued = boundary
    own = own_topology(V, F)
    assert (own["vertices"], own["triangles"]) == (report["vertices"], report["triangles"])
    assert own["used"] == own["vertices"]  # no stray vertex
    assert own["area"] == pytest.approx(report["area"], rel=area_rtol)
    assert own["repeated"] == 0 and own["min_area"] > 1e-14 * size**2
    if not glued:
        assert {k: own[k] for k in TOPOLOGY} == {k: report[k] for k in TOPOLOGY}
        bv = own["boundary_vertices"]
        assert (len(bv) > 0) == (report["boundary_loops"] > 0)
        if len(bv):
            d = distance_to_triangles(V[bv], T)
            assert d.max() <= rel * size, f"{(d > rel * size).sum()} of {len(bv)}: {d.max()}"
    return own


# ---------------------------------------------------------------- the paths
def _cli(capsys, *argv: str) -> dict:
    from flatbundle.core.app.cli import main

    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("order", ["1", "2"])
@pytest.mark.parametrize("name", list(INPUTS))
def test_cli_surface_writes_what_it_reports(name, order, tmp_path, capsys, boundaries):
    arg, extra = INPUTS[name]
    for suffix, reader in ((".ply", read_ply), (".obj", None)):
        out = _cli(capsys, "surface", arg, *extra, "--order", order, "--k", "4",
                   "--out", str(tmp_path / f"s{suffix}"))
        if reader is None:
            from flatbundle.core.mesh.surface_io import read_surface as reader
        V, F = reader(Path(out["file"]))
        check(V, F, out, boundaries[name])


@pytest.mark.parametrize("how", [["--cut"], ["--phases", "0.5"],
                                 ["--phases", "0.5", "--order", "2"]])
def test_cli_cut_and_real_character_surfaces_write_what_they_report(how, tmp_path, capsys,
                                                                  boundaries):
    """The harmonic cut and a character's real zero surface (phase ½) go through the same
    writer and report."""
    out = _cli(capsys, "surface", INPUTS["box-minus-torus"][0], *how, "--k", "4",
               "--out", str(tmp_path / "s.ply"))
    V, F = read_ply(Path(out["file"]))
    check(V, F, out, boundaries["box-minus-torus"])


def test_cli_sweep_step_files_have_the_reported_area_and_topology(tmp_path, capsys,
                                                                 boundaries):
    """``sweep --out``: a real step (phase ½) writes its surface; the step's row reports it."""
    out = _cli(capsys, "sweep", INPUTS["solid-torus"][0], "--phase-range", "0.5,0.5",
               "--steps", "1", "--k", "4", "--out", str(tmp_path))
    step = out["steps"][0]
    V, F = read_ply(Path(step["file"]))
    own = check(V, F, {**step, "vertices": len(V), "triangles": len(F), "components": 1,
                       "area": step["surface_area"]}, boundaries["solid-torus"])
    assert own["components"] == 1


def test_cli_cocycle_file_has_the_reported_counts(tmp_path, capsys):
    out = _cli(capsys, "surface", INPUTS["solid-torus"][0], "--k", "4",
               "--cocycle-out", str(tmp_path / "c.ply"))
    V, F = read_ply(Path(out["cocycle"]["file"]))
    assert (len(V), len(F)) == (out["cocycle"]["vertices"], out["cocycle"]["triangles"])
    assert len(np.unique(F)) == len(V)


def test_cli_surface_on_a_glued_manifold_writes_its_counts_and_area(tmp_path, capsys):
    """torus3: the file is cut along the cube's faces (more vertices than the welded surface),
    its counts and area are the report's."""
    out = _cli(capsys, "surface", "torus3", "--resolution", "coarse", "--k", "4",
               "--out", str(tmp_path / "s.ply"))
    V, F = read_ply(Path(out["file"]))
    own = check(V, F, out, (None, 1.0, True))
    assert own["vertices"] > out["welded_vertices"]


@pytest.mark.parametrize(("name", "order"), [("solid-torus", "2"), ("trefoil-preset", "1")])
def test_cli_run_writes_what_it_reports(name, order, tmp_path, capsys, boundaries):
    arg, extra = INPUTS[name]
    rep = _cli(capsys, "run", arg, *extra, "--order", order, "--k", "4", "--out", str(tmp_path))
    V, F = read_ply(Path(rep["files"]["surface"]))
    with np.load(rep["files"]["mesh"]) as z:  # the written mesh's own boundary
        T = _boundary_triangles(z["points"], z["tets"])
    check(V, F, rep["surface"], (T, boundaries[name][1], False))
    assert json.loads(Path(rep["files"]["report"]).read_text())["surface"] == rep["surface"]


@pytest.mark.parametrize(("name", "order"), [("box-minus-torus", 1), ("box-minus-torus", 2),
                                             ("trefoil-preset", 2)])
def test_job_protocol_writes_what_it_reports(name, order, tmp_path, boundaries):
    """The child's one-job path: spec in, ``result.json`` / ``result.npz`` out."""
    from flatbundle.core.app.job import run_and_write

    arg, extra = INPUTS[name]
    source = ({"kind": "preset", "name": arg} if extra else {"kind": "mesh", "path": arg})
    spec = {"action": "compute", "source": source, "resolution": "coarse" if extra else None,
            "order": order, "k": 4}
    msgs: list[dict] = []
    assert run_and_write(lambda: spec, tmp_path, msgs.append) == 0 and msgs[-1] == {"done": True}
    summary = json.loads((tmp_path / "result.json").read_text())
    with np.load(tmp_path / "result.npz") as z:
        V, F = z["surface_vertices"], z["surface_triangles"]
    check(V, F, summary["surface"], boundaries[name])


@pytest.mark.bpy
@pytest.mark.parametrize(("name", "order"), [("solid-torus", "1"), ("box-minus-torus", "2")])
def test_addon_mesh_is_what_it_reports(blender, name, order, boundaries):
    """The add-on's surface object: its mesh (float32 coordinates, as Blender stores them)
    against the summary it keeps and the panel's numbers."""
    bpy = blender
    s = bpy.context.scene.flatbundle
    s.source, s.mesh_path, s.k, s.order = "FILE", INPUTS[name][0], 4, order
    assert bpy.ops.flatbundle.compute() == {"FINISHED"}
    obj = next(o for o in bpy.data.objects if " surface " in o.name)
    me = obj.data
    V = np.empty(3 * len(me.vertices), dtype=np.float32)
    me.vertices.foreach_get("co", V)
    F = np.empty(3 * len(me.polygons), dtype=np.int32)
    assert all(len(p.vertices) == 3 for p in me.polygons)
    me.polygons.foreach_get("vertices", F)
    report = ast.literal_eval(obj["flatbundle_topology"])
    own = check(V.reshape(-1, 3).astype(np.float64), F.reshape(-1, 3).astype(np.int64), report,
                boundaries[name], rel=1e-6, area_rtol=1e-5)
    assert (s.euler_characteristic, s.boundary_loops, s.components, s.orientable) == tuple(
        own[k] for k in TOPOLOGY)


@pytest.mark.parametrize("order", [1, 2])
def test_smoothed_resolved_surface_is_written_as_reported(order, tmp_path):
    """A resolved fold (f = xy + small, as in test_crossings) is smoothed on display: the report
    taken after that is the smoothed file's (area included), and its boundary stays on the
    box's faces."""
    from flatbundle.core.mesh.structured import box_mesh
    from flatbundle.core.mesh.surface_io import write_surface
    from flatbundle.core.stages.spectrum.elements import node_positions
    from flatbundle.core.stages.spectrum.fem import tet_dofs
    from flatbundle.core.stages.surfaces.crossings import resolve_crossings, smooth_resolved
    from flatbundle.core.stages.surfaces.zeroset import zero_surface

    box = box_mesh((6, 6, 12), size=(2.0, 2.0, 4.0), origin=(-1.03, -0.97, -2.0))
    nodes, ndof = tet_dofs(box, order)
    X = np.zeros((ndof, 3))
    X[nodes.ravel()] = node_positions(box.corners, order).reshape(-1, 3)
    x, y, z = X.T
    rng = np.random.default_rng(7)
    f = x * y + 0.02 * np.cos(np.pi * z) + 0.01 * rng.uniform(-1, 1, ndof)
    res = resolve_crossings(box, f, order=order)
    surf = zero_surface(box, res.values, order=order)
    assert res.resolved and smooth_resolved(surf, res.region_nodes) > 0
    V, F = read_ply(write_surface(tmp_path / "s.ply", surf))
    T = _boundary_triangles(box.points, box.tets)
    check(V, F, surf.topology(), (T, 4.0, False))
