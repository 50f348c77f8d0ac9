"""Glued closed 3-manifolds (core/manifolds/) against independent truth: Euler characteristic,
vertex/edge classes of the dodecahedral gluings, dihedral angles measured in the metric,
volumes, H_1 and the number of real line bundles, and the Poincaré sphere spectrum."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial import cKDTree

from flatbundle.core.manifolds.catalog import glued_manifold, list_glued
from flatbundle.core.manifolds.dodecahedral import (
    PHI,
    _dodecahedron,
    dodecahedral_space,
    dodecahedron_inradius,
)
from flatbundle.core.manifolds.platycosms import platycosm
from flatbundle.core.mesh.quality import mesh_quality
from flatbundle.core.mesh.structured import torus3_mesh
from flatbundle.core.mesh.tetmesh import MeshError
from flatbundle.core.meshing.resolution import Resolution
from flatbundle.core.stages.spectrum import fem

SMALL = {"torus3": 3, "halfturn": 3, "quarterturn": 3, "hantzsche-wendt": 6,
         "poincare-sphere": 2, "seifert-weber": 3, "rp3": 2}

#: H_1(M; Z) as (rank, torsion invariant factors) — the established values
H1 = {"torus3": (3, ()), "halfturn": (1, (2, 2)), "quarterturn": (1, (2,)),
      "hantzsche-wendt": (0, (4, 4)), "poincare-sphere": (0, ()),
      "seifert-weber": (0, (5, 5, 5)), "rp3": (0, (2,))}


@pytest.fixture(scope="module")
def meshes():
    return {name: glued_manifold(name, SMALL[name]) for name in SMALL}


def test_preset_names():
    names = list_glued()
    for n in ("torus3", "halfturn", "quarterturn", "hantzsche-wendt", "poincare-sphere",
              "seifert-weber", "rp3"):
        assert n in names
    with pytest.raises(ValueError, match="unknown glued manifold"):
        glued_manifold("klein-bottle")
    assert glued_manifold("torus3", "coarse").n_tets == 6 * 27
    assert glued_manifold("poincare-sphere", "3").n_tets == 60 * 27
    with pytest.raises(ValueError, match="resolution"):
        glued_manifold("torus3", "huge")


@pytest.mark.parametrize("name", list(SMALL))
def test_closed_manifold(meshes, name):
    m = meshes[name]
    s = m.summary()
    assert s["closed"] and s["glued"] and s["components"] == 1
    # a closed 3-manifold has Euler characteristic 0
    assert s["vertices"] - s["edges"] + s["triangles"] - s["tets"] == 0
    assert (m.euclidean_volumes > 0).all()


def test_torus_matches_structured():
    a = platycosm("torus3", 4)
    b = torus3_mesh(4)
    assert a.n_tets == b.n_tets and a.n_vertices == b.n_vertices
    assert len(a.edges) == len(b.edges)


def test_box_sizes_and_volumes():
    assert fem.volume(platycosm("torus3", (3, 4, 5), size=(1.0, 2.0, 3.0))) == pytest.approx(6.0)
    assert fem.volume(platycosm("halfturn", (4, 4, 3), size=(2.0, 1.0, 0.5))) == pytest.approx(1.0)
    assert fem.volume(platycosm("hantzsche-wendt", (6, 6, 3), size=(1, 1, 0.5))) == pytest.approx(
        0.5)
    with pytest.raises(ValueError, match="square"):
        platycosm("quarterturn", (4, 3, 4))


def test_mismatched_faces_are_detected():
    # a quarter turn maps the Kuhn face diagonal (1,1) to (-1,1): faces do not match
    with pytest.raises(MeshError):
        platycosm("quarterturn", 4, pattern="kuhn")
    with pytest.raises(MeshError):
        platycosm("hantzsche-wendt", 6, pattern="kuhn")
    # too coarse: vertex ids do not form a simplicial complex
    with pytest.raises(MeshError):
        platycosm("torus3", 2)


def _vertex_ids(mesh, query):
    """Identified vertex id of domain points (found among the tet corners)."""
    tree = cKDTree(mesh.corners.reshape(-1, 3))
    d, j = tree.query(query)
    assert d.max() < 1e-9
    return mesh.tets.reshape(-1)[j]


@pytest.mark.parametrize("twist,n_vert,n_edge", [(1, 5, 10), (3, 1, 6), (5, 10, 15)])
def test_dodecahedral_classes(twist, n_vert, n_edge):
    """Known combinatorics: Poincaré sphere 5 vertex classes (of 4) and 10 edge classes (of 3);
    Seifert–Weber 1 and 6 (of 5); RP³ 10 and 15 (of 2); always 6 face classes."""
    mesh = dodecahedral_space(twist, 4)
    verts, normals, faces = _dodecahedron()
    e = np.stack([faces, np.roll(faces, -1, 1)], -1).reshape(-1, 2)
    e = np.unique(np.sort(e, 1), axis=0)
    assert len(e) == 30
    mid = 0.5 * (verts[e[:, 0]] + verts[e[:, 1]])
    # the vertices are the extreme points: circumradius fixes the scale (unit-inradius model)
    scale = np.linalg.norm(mesh.corners.reshape(-1, 3), axis=1).max() / np.linalg.norm(verts[0])
    assert len(np.unique(_vertex_ids(mesh, verts * scale))) == n_vert
    assert len(np.unique(_vertex_ids(mesh, mid * scale))) == n_edge
    assert len(np.unique(_vertex_ids(mesh, normals * scale))) == 6


def _metric_dihedral(metric, x, n1, n2):
    """Interior dihedral angle at x between planes with outward conormals n1, n2, in metric G."""
    Gi = np.linalg.inv(metric.tensor(x))
    c = n1 @ Gi @ n2 / np.sqrt((n1 @ Gi @ n1) * (n2 @ Gi @ n2))
    return np.degrees(np.pi - np.arccos(c))


@pytest.mark.parametrize("twist,angle", [(1, 120.0), (3, 72.0)])
def test_dihedral_angle_in_metric(twist, angle):
    """Edge classes of 3 (resp. 5) dodecahedra close up smoothly: the angle is 360°/class size,
    at every point along an edge, measured with the model metric tensor."""
    mesh = dodecahedral_space(twist, 2 if twist == 1 else 3)
    verts, normals, faces = _dodecahedron()
    geo = "spherical" if twist == 1 else "hyperbolic"
    d = dodecahedron_inradius(geo)
    f1, f2 = faces[0], None
    for j in range(1, 12):
        common = np.intersect1d(faces[j], f1)
        if len(common) == 2:
            f2 = j
            break
    a, b = verts[common] * d
    for t in (0.0, 0.3, 0.5):
        x = a + t * (b - a)
        assert _metric_dihedral(mesh.metric, x, normals[0], normals[f2]) == pytest.approx(
            angle, abs=1e-9)


@pytest.mark.parametrize("twist", [1, 3])
def test_pairings_are_isometries_on_faces(twist):
    """g(x) = R(x + 2dn) on the face n·x = -d preserves the metric on tangent vectors."""
    from flatbundle.core.manifolds.dodecahedral import _rotation

    geo = "spherical" if twist == 1 else "hyperbolic"
    mesh = dodecahedral_space(twist, 2 if twist == 1 else 3)
    d = dodecahedron_inradius(geo)
    verts, normals, faces = _dodecahedron()
    n = normals[0]
    R = _rotation(n, 2 * np.pi * twist / 10)
    opp = np.flatnonzero(np.isclose(normals @ n, -1))[0]
    x = verts[faces[opp]].mean(0) * d * 0.4 + verts[faces[opp][0]] * d * 0.6  # on face -n
    assert x @ n == pytest.approx(-d)
    gx = R @ (x + 2 * d * n)
    assert gx @ n == pytest.approx(d)
    t1 = verts[faces[opp][1]] - verts[faces[opp][0]]
    t2 = np.cross(n, t1)
    G0, G1 = mesh.metric.tensor(x), mesh.metric.tensor(gx)
    for u in (t1, t2, t1 + 2 * t2):
        assert u @ G0 @ u == pytest.approx((R @ u) @ G1 @ (R @ u), rel=1e-12)


def test_volumes(meshes):
    for name in ("torus3", "halfturn", "quarterturn", "hantzsche-wendt"):
        assert fem.volume(meshes[name]) == pytest.approx(1.0)
    # round S³ of radius 1 has volume 2π²; the binary icosahedral group has order 120
    assert fem.volume(meshes["poincare-sphere"]) == pytest.approx(2 * np.pi**2 / 120, rel=1e-6)
    # Seifert–Weber hyperbolic volume 11.19900 (the integrand blows up near the vertices)
    assert fem.volume(dodecahedral_space(3, 4)) == pytest.approx(11.199, rel=1e-3)
    # RP³ preset: Euclidean dodecahedron of inradius 1, V = (15+7√5)/4 a³
    a = 2.0 / np.sqrt((25 + 11 * np.sqrt(5)) / 10)
    assert fem.volume(meshes["rp3"]) == pytest.approx((15 + 7 * np.sqrt(5)) / 4 * a**3)
    assert PHI == pytest.approx(2 * np.cos(np.pi / 5))


def test_klein_model_inside_ball(meshes):
    r = np.linalg.norm(meshes["seifert-weber"].corners, axis=2).max()
    assert 0.95 < r < 0.96  # circumradius tanh(1.3826...) of the 72° dodecahedron


def test_quality(meshes):
    q = mesh_quality(meshes["torus3"])
    assert q["min_dihedral_deg"] == pytest.approx(45.0) and q["max_dihedral_deg"] == pytest.approx(
        90.0)
    for name in ("quarterturn", "poincare-sphere", "seifert-weber"):
        q = mesh_quality(meshes[name])
        assert q["min_dihedral_deg"] > 30.0 and q["radius_ratio_min"] > 0.6


def _topology():
    from flatbundle.core.stages.topology.homology import compute_topology

    return compute_topology


@pytest.mark.parametrize("name", list(SMALL))
def test_h1_and_real_line_bundles(meshes, name):
    compute_topology = _topology()
    topo = compute_topology(meshes[name])
    rank, torsion = H1[name]
    assert topo.h1_rank == rank
    assert tuple(sorted(topo.h1_torsion)) == torsion
    # real line bundles ↔ H^1(M; Z2) = Hom(H_1, Z2): rank + number of even torsion factors
    n_z2 = rank + sum(1 for t in torsion if t % 2 == 0)
    assert len(topo.z2_cocycles) == n_z2
    assert 2 ** n_z2 == {"torus3": 8, "halfturn": 8, "quarterturn": 4, "hantzsche-wendt": 4,
                         "poincare-sphere": 1, "seifert-weber": 1, "rp3": 2}[name]
    assert topo.orientable


def test_poincare_sphere_spectrum():
    """S³/I* of radius 1: the first nonzero eigenvalue is 12·14 = 168 with multiplicity 13, none
    in (0, 168); the next is 20·22 = 440 (P2, 2172 DOFs, within 0.5 %)."""
    from flatbundle.core.stages.spectrum.spectrum import compute_spectrum

    sp = compute_spectrum(glued_manifold("poincare-sphere", 3), order=2, k=15)
    lam = np.sort(sp.eigenvalues)
    assert abs(lam[0]) < 1e-6
    assert np.all(np.abs(lam[1:14] / 168.0 - 1) < 5e-3)
    assert abs(lam[14] / 440.0 - 1) < 2e-2


def test_torus3_unknot_flat_membrane():
    """Paper Fig. 10: the unknot tube in T³ spans a flat disc (the plane z = 1/2 by symmetry, to
    round-off of the Kuhn grid's asymmetry); near the wall of a box the membrane bends."""
    from flatbundle.core.manifolds.carving import disc_cocycle
    from flatbundle.core.manifolds.platycosms import torus3_minus_cells, unknot_cells
    from flatbundle.core.mesh.structured import box_mesh, carve_cells
    from flatbundle.core.stages.bundle.bundle import make_bundle
    from flatbundle.core.stages.spectrum.spectrum import compute_spectrum
    from flatbundle.core.stages.surfaces.zeroset import zero_surface

    n = 12
    mesh = glued_manifold("torus3-unknot", n)
    assert mesh.closed is False and mesh.n_boundary_components == 1
    dev, lam = {}, {}
    for kind, zc in (("torus", 0.5), ("torus", 0.75), ("box", 0.75)):
        cells = unknot_cells(n, center=(0.5, 0.5, zc))
        m = (torus3_minus_cells(n, cells) if kind == "torus"
             else carve_cells(box_mesh(n), n, cells))
        b = make_bundle(m, disc_cocycle(m, z=zc))
        sp = compute_spectrum(m, b.psi(1), order=1, k=2)
        zs = zero_surface(m, sp.eigenvectors[:, 0], b.psi(1), order=1)
        t = zs.topology()
        assert t["euler_characteristic"] == 1 and t["boundary_loops"] == 1  # a disc
        dev[kind, zc] = np.abs(zs.vertices[:, 2] - zc).max()
        lam[kind, zc] = sp.eigenvalues[0]
    h = 1.0 / n
    assert dev["torus", 0.5] < 0.02 * h and dev["torus", 0.75] < 0.02 * h
    assert dev["box", 0.75] > 10 * dev["torus", 0.75]
    # T³ is homogeneous: moving the tube is an isometry and leaves the spectrum unchanged
    assert lam["torus", 0.75] == pytest.approx(lam["torus", 0.5], rel=1e-8)


def test_isometric_complements_rotated_object():
    """An asymmetric object and its image under a 90° rotation of T³ (which changes the Kuhn
    triangulation around it): same spectrum up to discretization; P2 much closer than P1."""
    from flatbundle.core.manifolds.platycosms import torus3_minus_cells
    from flatbundle.core.stages.spectrum.spectrum import compute_spectrum

    loop = np.array([(0, 0, 0), (1, 0, 0), (2, 0, 0), (2, 1, 0), (2, 1, 1), (2, 2, 1),
                     (1, 2, 1), (0, 2, 1), (0, 2, 0), (0, 1, 0)])
    rot = loop @ np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]]).T
    m1 = torus3_minus_cells(6, loop + 1)
    m2 = torus3_minus_cells(6, rot - rot.min(0) + 2)
    d = {}
    for order in (1, 2):
        a = compute_spectrum(m1, order=order, k=12).eigenvalues
        b = compute_spectrum(m2, order=order, k=12).eigenvalues
        d[order] = np.abs(a[1:] - b[1:]).max() / a[-1]
    assert d[1] > 1e-4  # the meshes really differ
    assert d[2] < 0.25 * d[1]


def test_klein_to_poincare():
    from flatbundle.core.manifolds.dodecahedral import klein_to_poincare

    x = np.array([[0.0, 0.0, 0.0], [0.6, 0.0, 0.0], [0.0, 0.0, -0.99]])
    y = klein_to_poincare(x)
    # distance from 0: Klein r = tanh(s), Poincaré r = tanh(s/2)
    s = np.arctanh(np.linalg.norm(x, axis=1))
    assert np.allclose(np.linalg.norm(y, axis=1), np.tanh(s / 2))


# ---------------------------------------------------------------------- presets (TOML)
GLUED_PRESETS = ("torus3", "torus3-unknot", "torus3-unknot-smooth", "halfturn", "quarterturn",
                 "hantzsche-wendt", "poincare-sphere", "seifert-weber", "rp3",
                 "seifert-weber-unknot", "poincare-sphere-unknot")


def test_glued_presets_are_toml_files():
    from flatbundle.core.app.cli import main
    from flatbundle.core.app.presets import list_presets, load_preset

    by_name = {p.name: p for p in list_presets()}
    for name in GLUED_PRESETS:
        p = by_name[name]
        assert p.domain["type"] == "glued" and p.domain["name"] in list_glued()
        assert p.figure and p.k >= 1 and p.order in (1, 2)
    assert by_name["torus3-unknot-smooth"].flip == ("K",)
    assert load_preset("seifert-weber").flip_mode == "none"
    assert load_preset("seifert-weber").eigen_index == 1  # the constant is mode 0
    assert load_preset("rp3").flip_mode == "all" and load_preset("rp3").flip == ()
    assert all(n in list_glued() for n in ("torus3", "seifert-weber-unknot"))  # CLI names
    import contextlib
    import io
    import json

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["presets", "--json"]) == 0
    names = [r["name"] for r in json.loads(buf.getvalue())["presets"]]
    assert len(names) == len(set(names)) and set(GLUED_PRESETS) <= set(names)


def test_torus3_axis_loops_name_the_eight_classes():
    """The axis loops x, y, z (polylines across the cube, ends glued: closed=False) detect
    H^1(T³; Z2) = Z2³: the holonomy matrix is invertible and the classes are "flip around x" ..."""
    from flatbundle.core.app.pipeline import Pipeline
    from flatbundle.core.app.presets import build_preset_domain
    from flatbundle.core.stages.topology.naming import as_loop, loop_holonomies

    d = build_preset_domain("torus3", resolution=Resolution("coarse"))
    assert d.kind == "glued" and d.component_names == ["x", "y", "z"]
    assert np.allclose(np.asarray(d.box), [[0, 0, 0], [1, 1, 1]])
    assert [as_loop(lp)[1] for lp in d.loops] == [False] * 3
    pipe = Pipeline(d)
    H = loop_holonomies(d.mesh, pipe.topology.z2_cocycles, d.loops)
    assert round(abs(np.linalg.det(H.astype(float)))) % 2 == 1
    assert pipe.generator_names == ["flip around x", "flip around y", "flip around z"]
    # generator "flip around x": its zero set is a plane x = const (a flat torus)
    res = pipe.run([1, 0, 0], order=1, k=2)
    assert res.eigenvalues[0] == pytest.approx(4 * np.pi**2 / 4, rel=0.15)  # (2π·1/2)²
    v = np.asarray(res.surface.vertices)
    assert np.ptp(v[:, 0]) < 1e-9 and res.surface.topology()["euler_characteristic"] == 0


def test_run_torus3_unknot_smooth_flat_membrane(tmp_path):
    """`flatbundle run torus3-unknot-smooth`: the class flipping around the knot K only spans a
    flat disc (Fig. 10 right), at height 1/2 to a small fraction of the mesh size."""
    from flatbundle.core.app.run import run_source
    from flatbundle.core.mesh.surface_io import read_surface
    from flatbundle.core.meshing.gmsh_bridge import gmsh_available

    if not gmsh_available():
        pytest.skip("gmsh is not available")
    r = run_source("torus3-unknot-smooth", tmp_path, resolution=Resolution("coarse"))
    assert r["info"]["h1"] == {"rank": 4, "torsion": []}
    assert r["generators"] == ["flip around x", "flip around y", "flip around z", "flip around K"]
    assert r["class"] == "flip around K"
    s = r["surface"]
    assert (s["euler_characteristic"], s["boundary_loops"], s["components"]) == (1, 1, 1)
    assert s["watertight"] and s["boundary_on_dM"]
    assert s["area"] == pytest.approx(np.pi * (0.25 - 0.09) ** 2, rel=0.05)  # flat annulus-free
    V, _ = read_surface(r["files"]["surface"])
    assert np.abs(V[:, 2] - 0.5).max() < 0.01
    assert r["domain"]["box"] == [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]


def test_job_glued_preset_extras():
    """The add-on's job on a glued preset: named generators, the cube as wire box, the tube."""
    from flatbundle.core.app.job import run_job

    s, a = run_job({"action": "analyze", "source": {"kind": "preset", "name": "torus3-unknot"},
                    "resolution": "coarse"})
    assert s["generators"] == ["flip around x", "flip around y", "flip around z", "flip around K"]
    assert s["holonomy"] == [0, 0, 0, 1]
    assert a["box"].shape == (2, 3) and len(a["tube_triangles"]) > 0
    s, a = run_job({"action": "analyze", "source": {"kind": "preset", "name": "seifert-weber"},
                    "resolution": "coarse"})
    assert s["holonomy"] == [] and "box" not in a


# ---------------------------------------------------------------------- carved objects
def test_seifert_weber_minus_unknot():
    """SWS minus an unknotted solid torus in a ball: H_1 = Z ⊕ (Z5)³, so exactly one nontrivial
    real line bundle (flip around K); its zero surface is a watertight spanning surface with
    boundary on the tube — a disc, as the unknot bounds one in the ball."""
    from flatbundle.core.app.pipeline import Pipeline
    from flatbundle.core.app.presets import build_preset_domain
    from flatbundle.core.stages.topology.naming import loop_holonomies

    d = build_preset_domain("seifert-weber-unknot", resolution=Resolution("coarse"))
    m = d.mesh
    assert m.glued and not m.closed and m.n_boundary_components == 1 and m.n_components == 1
    pipe = Pipeline(m)
    t = pipe.topology
    assert (t.h1_rank, tuple(t.h1_torsion), t.n_z2) == (1, (5, 5, 5), 1)
    assert loop_holonomies(m, t.z2_cocycles, d.loops).tolist() == [[1]]  # the meridian K
    res = pipe.run([1], order=1, k=2)
    s = res.surface.topology()
    assert s["watertight"] and s["boundary_on_dM"] and s["orientable"]
    assert (s["euler_characteristic"], s["boundary_loops"], s["components"]) == (1, 1, 1)
    assert res.eigenvalues[0] > 0
    # Riemannian volume: SWS (11.199) minus the tube, hyperbolic metric
    from flatbundle.core.app.report import topology_summary

    assert 10.5 < topology_summary(m, t)["volume"] < 11.199


def test_poincare_sphere_minus_unknot():
    from flatbundle.core.manifolds.carving import carved_dodecahedral
    from flatbundle.core.stages.topology.homology import compute_topology

    m, curves = carved_dodecahedral("poincare-sphere", 5)
    t = compute_topology(m)
    assert (t.h1_rank, tuple(t.h1_torsion), t.n_z2) == (1, (), 1)
    assert m.metric.name != "euclidean"


def test_carve_cleans_up_pinches():
    """A thin trefoil tube on a coarse mesh: removal by centroid pinches the rest; the cleanup
    grows the carved set until the result is a manifold with boundary (validated)."""
    from flatbundle.core.manifolds.carving import carve, carved_dodecahedral, tube_inside

    info: dict = {}
    m, _ = carved_dodecahedral("seifert-weber", 4, "trefoil", 0.6, 0.1, info=info,
                               method="staircase")
    assert info["rounds"] >= 1 and info["grown"] > 0
    m.check_manifold()
    assert not m.closed and m.n_components == 1
    base = glued_manifold("torus3", 4)
    with pytest.raises(MeshError, match="no tet centroid"):
        carve(base, tube_inside([np.array([[0.5, 0.5, 0.5], [0.51, 0.5, 0.5],
                                           [0.5, 0.51, 0.5]])], 1e-4))


def test_unroll_periodic():
    from flatbundle.core.manifolds.platycosms import unroll_periodic

    V = np.array([[0.1, 0.2, 0.3], [0.9, 0.2, 0.3], [0.5, 0.8, 0.3]])
    F = np.array([[0, 1, 2]])
    box = (np.zeros(3), np.array([1.0, 2.0, 3.0]))
    Vu, Fu = unroll_periodic(V, F, box)
    assert Vu.shape == (81, 3) and Fu.shape == (27, 3)
    assert np.allclose(Vu[:3], V)  # central copy first
    shifts = np.round((Vu[Fu[:, 0]] - V[0]) / [1.0, 2.0, 3.0]).astype(int)
    assert {tuple(s) for s in shifts} == set(itertools.product((-1, 0, 1), repeat=3))
    Vx, Fx = unroll_periodic(V, F, box, copies=2, axes=(0,))
    assert len(Fx) == 5 and np.allclose(np.sort(Vx[Fx[:, 0], 0]), 0.1 + np.arange(-2, 3))


def test_too_thin_carved_tube_is_one_clear_error():
    """At subdivision m = 4 the staircase tube of the carved Poincaré sphere is not a solid
    torus: the pipeline compares H_1 with the domain's known H_1 (Z) and says what to do."""
    from flatbundle.core.app.pipeline import Pipeline
    from flatbundle.core.manifolds.catalog import glued_domain
    from flatbundle.core.mesh import MeshError

    stair = {"method": "staircase"}
    assert Pipeline(glued_domain("poincare-sphere-unknot", 5, stair)).topology.h1_rank == 1
    with pytest.raises(MeshError, match=r"too thin for subdivision m = 4.*m >= 5"):
        _ = Pipeline(glued_domain("poincare-sphere-unknot", 4, stair)).topology
