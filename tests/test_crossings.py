"""Near-crossings of a zero set, decided one way (core/stages/surfaces/crossings.py).

Independent truth: the zero set of x·y + r(z) in a box is two crossing planes resolved by the
sign of r; with r of one sign it is two disjoint strips (χ 2), and every sign change of r
along the double line adds a saddle (χ drops by one per change). The resolution must give
the two strips whatever r does, and leave regular surfaces alone."""

import numpy as np
import pytest

from flatbundle.core.mesh.structured import box_mesh
from flatbundle.core.stages.surfaces.crossings import (
    near_singular_tets,
    product_fit,
    product_section,
    resolve_crossings,
    smooth_resolved,
    zero_set_euler,
)
from flatbundle.core.stages.surfaces.zeroset import zero_surface


@pytest.fixture(scope="module")
def box():
    return box_mesh((12, 12, 24), size=(2.0, 2.0, 4.0), origin=(-1.03, -0.97, -2.0))


def _topo(mesh, f, psi=None, order=1):
    t = zero_surface(mesh, f, psi, order).topology()
    return t["euler_characteristic"], t["components"], t["boundary_loops"]


@pytest.mark.parametrize("changes", [0, 1, 2, 4])
def test_two_crossing_planes_resolve_to_two_strips(box, changes):
    x, y, z = box.points.T
    r = 0.02 * (np.cos(np.pi * changes * (z + 2.0) / 4.0) if changes else np.ones_like(z))
    f = x * y + r
    raw = _topo(box, f)
    assert raw[:2] == (2 - changes, 2 if not changes else 1)  # a saddle per change of sign
    res = resolve_crossings(box, f)
    if changes == 1:  # one saddle alone is kept by the gradient test (it may be f's own) …
        assert res.resolved == 0 and np.array_equal(res.values, f)
        _, double = product_fit(box, f, None, [(x, None), (y, None)])
        res = resolve_crossings(box, f, seeds=double)  # … but not on a product's double line
    assert _topo(box, res.values) == (2, 2, 2)  # two disjoint strips (discs), one loop each
    if changes:
        assert res.resolved == 1 and res.moved_nodes > 0
    # nodes away from the double line are untouched (the region: |∇f| = |(y, x)| below 0.3 ×
    # its median on the zero set, and one more ring of cells)
    far = np.hypot(x, y) > 0.6
    assert np.array_equal(res.values[far], f[far])


def _fold_angles(V, F, vertices):
    """Angles (degrees) between the normals of the two triangles at each edge that has an end
    in ``vertices`` (the display surface is oriented coherently away from a seam)."""
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n /= np.linalg.norm(n, axis=1)[:, None]
    e = np.sort(np.stack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]], 1).reshape(-1, 2), 1)
    key = e[:, 0] * len(V) + e[:, 1]
    o = np.argsort(key, kind="stable")
    k, fi, eo = key[o], np.repeat(np.arange(len(F)), 3)[o], e[o]
    pair = np.flatnonzero((k[1:] == k[:-1]) & np.isin(eo[1:], vertices).any(1))
    dots = (n[fi[pair]] * n[fi[pair + 1]]).sum(1)
    return np.degrees(np.arccos(np.clip(dots, -1.0, 1.0)))


def test_the_resolved_region_is_smoothed_and_nothing_else_moves(box):
    """x·y + r with node noise of the size of r: the resolved neck's rim follows the noise (a
    sawtooth of one cell). smooth_resolved moves only display vertices whose triangles all come
    from the region's tets (and one ring), by less than a cell, and flattens the sawtooth; the
    welded surface (topology, welded area) is that of the zero set, while the reported area
    is that of the smoothed surface (the one written)."""
    x, y, z = box.points.T
    rng = np.random.default_rng(7)
    f = x * y + 0.02 * np.cos(np.pi * z) + 0.01 * rng.uniform(-1, 1, len(x))
    res = resolve_crossings(box, f)
    assert res.resolved >= 1 and res.region_nodes.size > 0
    surf = zero_surface(box, res.values)
    V0, top0, area0 = surf.vertices.copy(), dict(surf.topology()), surf.area
    moved = smooth_resolved(surf, res.region_nodes)
    assert moved > 0
    d = np.linalg.norm(surf.vertices - V0, axis=1)
    assert d.max() < 1.0 / 6  # below one cell edge (h = 1/6)
    far = np.hypot(V0[:, 0], V0[:, 1]) > 0.95  # beyond the region and its ring: in place
    assert far.any() and np.array_equal(surf.vertices[far], V0[far])
    changed = np.flatnonzero(d > 0)
    before = _fold_angles(V0, surf.triangles, changed)
    after = _fold_angles(surf.vertices, surf.triangles, changed)
    assert np.mean(after) < 0.6 * np.mean(before)
    top1 = surf.topology()
    assert {k: v for k, v in top1.items() if k != "area"} == {
        k: v for k, v in top0.items() if k != "area"}  # the welded surface: the zero set's
    assert top1["area"] == surf.area != area0  # the report's area is the smoothed surface's
    assert abs(surf.area - area0) < 0.05 * area0
    assert smooth_resolved(surf, np.zeros(0, np.int64)) == 0  # nothing resolved: nothing moves


def test_the_euler_count_equals_the_surface_topology(box):
    rng = np.random.default_rng(3)
    x, y, z = box.points.T
    for f in (x * y + 0.02 * np.cos(np.pi * z), x + 0.3 * y**2 - 0.2,
              np.sin(3 * x) * np.cos(2 * y) + 0.1 * z, rng.standard_normal(len(x))):
        assert zero_set_euler(box, f) == _topo(box, f)[0]


def test_a_regular_sheet_with_a_flat_patch_is_left_alone(box):
    """f = x·(0.02 + y²) has |∇f| far below its median near y = 0: low-gradient cells, but
    no near-crossing. Moving them would not raise χ, so nothing moves."""
    x, y, _ = box.points.T
    f = x * (0.02 + y**2)
    res = resolve_crossings(box, f)
    assert res.cells > 0 and res.resolved == 0 and res.moved_nodes == 0
    assert np.array_equal(res.values, f)


def test_a_product_seeds_the_whole_double_curve(box):
    """The product fit of f = x·y + r against the factors x and y is exact-ish (corr ≈ 1), and
    its double tets are those around the z axis; as seeds they make one region."""
    x, y, z = box.points.T
    f = x * y + 0.02 * np.cos(np.pi * z)
    corr, double = product_fit(box, f, None, [(x, np.ones((box.n_tets, 4))),
                                              (y, np.ones((box.n_tets, 4)))])
    assert corr > 0.99
    cen = box.points[box.tets].mean(1)
    assert double.any() and np.hypot(cen[double, 0], cen[double, 1]).max() < 0.35
    alone = resolve_crossings(box, f, rho=1e-9, seeds=double)  # the seeds alone: one region
    assert alone.regions == 1 and alone.cells == double.sum()
    res = resolve_crossings(box, f, seeds=double)
    assert res.regions == 1 and _topo(box, res.values) == (2, 2, 2)
    # the fitted product is c·x·y with c the least-squares factor (here 1: r is orthogonal-ish)
    g = product_section(box, f, None, [(x, None), (y, None)])
    c = g[np.argmax(np.abs(x * y))] / (x * y)[np.argmax(np.abs(x * y))]
    assert np.allclose(g, c * x * y) and c == pytest.approx(1.0, abs=0.05)
    # the gradient test alone marks a wider tube around the same axis
    ns = near_singular_tets(box, f)
    assert ns.sum() > double.sum() and np.hypot(cen[ns, 0], cen[ns, 1]).max() < 0.75


def test_p2_sections_are_resolved_on_their_sub_tets():
    from flatbundle.core.stages.spectrum.fem import tet_dofs

    mesh = box_mesh((6, 6, 12), size=(2.0, 2.0, 4.0), origin=(-1.03, -0.97, -2.0))
    _, ndof = tet_dofs(mesh, 2)
    n = mesh.n_vertices
    P = np.concatenate([mesh.points, mesh.points[mesh.edges].mean(1)])
    assert len(P) == ndof
    x, y, z = P.T
    f = x * y + 0.02 * np.cos(np.pi * 2 * (z + 2.0) / 4.0)
    assert zero_set_euler(mesh, f, None, 2) == _topo(mesh, f, None, 2)[0]
    res = resolve_crossings(mesh, f, order=2)
    assert _topo(mesh, res.values, None, 2) == (2, 2, 2)
    assert n < ndof


def test_bad_arguments_say_what_is_wrong(box):
    with pytest.raises(ValueError, match="order"):
        resolve_crossings(box, np.zeros(box.n_vertices), order=3)
    with pytest.raises(ValueError, match="rho"):
        resolve_crossings(box, np.zeros(box.n_vertices), rho=0.0)


# ---------------------------------------------------------------- on the link presets
def _key(top):
    return (top["euler_characteristic"], top["boundary_loops"], top["components"],
            top["orientable"])


@pytest.fixture(scope="module")
def borromean():
    from flatbundle.core.app.source_spec import open_source

    return {level: open_source("borromean-rings", level).pipeline()
            for level in ("coarse", "preview")}


def test_a_two_flip_class_resolves_to_the_same_surface_on_two_meshes(borromean):
    """Borromean rings, flip around A and B: f ≈ f_A·f_B (corr > 0.99), so the raw zero set is
    near the two crossing discs Σ_A ∪ Σ_B and its χ is −3 at coarse and −5 at preview (the
    resolution study). Resolved, the double arc is decided one way on both meshes: one
    orientable piece of χ −2 = χ(Σ_A) + χ(Σ_B) with four boundary loops (the discs' two
    longitudes and two meridian pairs joined across the arc), with the discs' area."""
    for pipe in borromean.values():
        h = pipe.resolve(flip=["A", "B"])
        raw = pipe.surface(h, 1, 4, 0, crossings="raw").topology()
        top = pipe.surface(h, 1, 4, 0).topology()
        assert _key(top) == (-2, 4, 1, True)
        assert raw["euler_characteristic"] < -2 and "crossings" not in raw
        c = top["crossings"]
        assert c["product_corr"] > 0.99 and c["regions_resolved"] >= 1
        assert c["raw"] == {k: raw[k] for k in ("euler_characteristic", "boundary_loops",
                                                "components", "orientable")}
        assert top["watertight"] and top["boundary_on_dM"]
        one = [pipe.surface(pipe.resolve(flip=[x]), 1, 4, 0).topology() for x in "AB"]
        assert top["euler_characteristic"] == sum(t["euler_characteristic"] for t in one)
        # the sheets follow the two discs up to the neck: the area is theirs to a few %
        # (shifting f itself there instead parted them along the whole crossing: −7 %)
        union = sum(t["welded_area"] for t in one)
        assert abs(top["welded_area"] - union) < 0.06 * union


def test_one_flip_classes_are_left_as_they_are(borromean):
    pipe = borromean["coarse"]
    h = pipe.resolve(flip=["A"])
    top = pipe.surface(h, 1, 4, 0).topology()
    assert top["crossings"]["moved_nodes"] == 0 and top["crossings"]["product_corr"] is None
    assert _key(top) == _key(pipe.surface(h, 1, 4, 0, crossings="raw").topology())


def test_the_whitehead_clasp_is_resolved_to_a_genus_one_seifert_surface():
    """Whitehead link, flip around the clasped component B: a single flip, but its zero set
    folds onto itself at the clasp (raw χ −4 at coarse, −7, −9, −9 finer). Resolved: the
    genus-1 Seifert surface of B in the complement of A (χ −1, one boundary loop, orientable),
    the same on every level of the study."""
    from flatbundle.core.app.source_spec import open_source

    pipe = open_source("whitehead-link", "coarse").pipeline()
    h = pipe.resolve(flip=["B"])
    top = pipe.surface(h, 1, 4, 0).topology()
    assert _key(top) == (-1, 1, 1, True) and top["genus"] == 1
    assert top["crossings"]["raw"]["euler_characteristic"] < -1
    assert top["crossings"]["smoothed_vertices"] > 0  # the fold's rim, smoothed for display


def test_cli_and_job_spec_choose_the_mode(capsys):
    import json

    from flatbundle.core.app.cli import main
    from flatbundle.core.app.job import JobError, run_job

    base = ["surface", "borromean-rings", "--resolution", "coarse", "--flip", "A,B", "--k", "4",
            "--json"]
    out = {}
    for mode in ("resolve", "raw"):
        assert main([*base, "--crossings", mode]) == 0
        out[mode] = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["resolve"]["euler_characteristic"] == -2
    assert out["raw"]["euler_characteristic"] == out["resolve"]["crossings"]["raw"][
        "euler_characteristic"] and "crossings" not in out["raw"]
    spec = {"source": {"kind": "preset", "name": "borromean-rings"}, "resolution": "coarse",
            "holonomy": [1, 1, 0], "k": 4}
    summary, _ = run_job({**spec, "crossings": "raw"})
    assert summary["surface"]["euler_characteristic"] == out["raw"]["euler_characteristic"]
    with pytest.raises(JobError, match="'crossings' must be \"resolve\" or \"raw\""):
        run_job({**spec, "crossings": "sideways"})
