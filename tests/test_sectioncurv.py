"""Mean curvature from the section (sectioncurv) and the cotan estimate, against level sets with
known curvature: spheres and cylinders in a (jittered) structured box, planes in the 3-torus."""

from __future__ import annotations

import numpy as np
import pytest

from flatbundle.core.mesh.locate import locate_points
from flatbundle.core.mesh.structured import box_mesh
from flatbundle.core.mesh.tetmesh import TetMesh
from flatbundle.core.stages.spectrum.elements import node_positions
from flatbundle.core.stages.spectrum.fem import tet_dofs
from flatbundle.core.stages.surfaces.curvature import surface_curvature
from flatbundle.core.stages.surfaces.sectioncurv import (
    curvature_summary,
    section_curvature,
    section_mean_curvature,
)
from flatbundle.core.stages.surfaces.zeroset import zero_surface

R = 0.3


def _mesh(n: int, jitter: float = 0.0) -> TetMesh:
    m = box_mesh(n)
    if not jitter:
        return m
    rng = np.random.default_rng(0)
    move = ~m.boundary_vertex_mask[:, None]
    return TetMesh.from_arrays(m.points + jitter / n * rng.uniform(-1, 1, m.points.shape) * move,
                               m.tets)


def _nodal(m: TetMesh, order: int, fn) -> np.ndarray:
    nodes, ndof = tet_dofs(m, order)
    f = np.zeros(ndof)
    f[nodes.ravel()] = fn(node_positions(m.corners, order).reshape(-1, 3))
    return f


def sphere(X):
    return ((X - 0.5) ** 2).sum(1) - R * R


def cylinder(X):
    return np.sqrt(((X[:, :2] - 0.5) ** 2).sum(1)) - R


def test_p2_exact_for_a_quadratic_on_the_sphere():
    """f = |x|² - r² is in P2: at points on the sphere every form gives 1/r to rounding, with
    the sign of the normal towards f > 0 (outwards); -f flips it."""
    m = _mesh(6, 0.15)
    rng = np.random.default_rng(1)
    d = rng.normal(size=(200, 3))
    pts = 0.5 + R * d / np.linalg.norm(d, axis=1, keepdims=True)
    t = locate_points(m, pts)
    f = _nodal(m, 2, sphere)
    for lap in ("tangential", "hessian"):
        assert np.allclose(section_mean_curvature(m, f, None, 2, pts, t, lap), 1 / R, rtol=1e-9)
        assert np.allclose(section_mean_curvature(m, -f, None, 2, pts, t, lap), -1 / R,
                           rtol=1e-9)
    # the "eigen" form drops Δf (= 0 only for eigenfunctions): here it gives -½ f_nn/|∇f|
    assert np.allclose(section_mean_curvature(m, f, None, 2, pts, t, "eigen"), -0.5 / R)


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("fn,exact", [(sphere, 1 / R), (cylinder, 0.5 / R)])
def test_level_set_curvature_converges(order, fn, exact):
    """Area-weighted mean H of the marched level set on a jittered mesh: O(h²) in the mean,
    and the L1 error ∫|H - H_exact|/A decreases (pointwise convergence)."""
    mean_err, l1 = [], []
    for n in (8, 16):
        m = _mesh(n, 0.15)
        s = zero_surface(m, _nodal(m, order, fn), None, order)
        V, F = s.vertices, s.triangles
        P = V[F]
        a = 0.5 * np.linalg.norm(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), axis=1)
        H = section_mean_curvature(m, s.section[0], None, order, P.mean(1),
                                   s.triangle_tets[s.display_index])
        assert np.all(H > 0)  # normals towards f > 0: outwards
        mean_err.append(abs((a * H).sum() / a.sum() - exact))
        l1.append((a * np.abs(H - exact)).sum() / a.sum())
        keys = surface_curvature(s)
        inner = ~m.boundary_vertex_mask[m.tets[s.triangle_tets[s.display_index]]].any(1)
        assert keys["section_mean_abs_mean_curvature"] == pytest.approx(
            (a * np.abs(H))[inner].sum() / a[inner].sum())  # tets on ∂M left out
        assert keys["mean_abs_mean_curvature"] == pytest.approx(exact, rel=0.1 if n > 8 else 0.2)
        q = keys["section_mean_curvature_quantiles"]
        assert len(q) == 3 and q[0] <= q[1] <= q[2]
    rate = np.log2(mean_err[0] / mean_err[1])
    print(f"P{order} {fn.__name__}: mean error {mean_err}, rate {rate:.2f}; L1 {l1}")
    assert rate > 1.5 and mean_err[1] < 0.02 * exact
    assert l1[1] < 0.8 * l1[0] and l1[1] < 0.1 * exact


def test_plane_in_the_3torus_is_flat():
    """The zero set of the lowest eigenfunction flipping around x in T³ is a plane x = c:
    both estimates give H = 0 (the tangential form up to the eigensolver tolerance), P1 and P2."""
    from flatbundle.core.app.source_spec import open_source

    pipe = open_source("torus3", "coarse").pipeline()
    for order in (1, 2):
        s = pipe.surface(pipe.default_class, order, 2, 0)
        k = surface_curvature(s)
        assert k["section_mean_abs_mean_curvature"] < 1e-4  # eigensolver tolerance
        assert k["section_mean_curvature_quantiles"][2] < 1e-4
        assert k["mean_abs_mean_curvature"] < 1e-3


def test_summary_is_area_weighted():
    s = curvature_summary(np.array([1.0, -3.0, np.nan]), np.array([3.0, 1.0, 5.0]))
    assert s["mean"] == pytest.approx(1.5) and s["quantiles"] == [1.0, 3.0, 3.0]
    assert curvature_summary(np.array([np.nan]), np.ones(1))["mean"] is None


def test_cut_surface_has_no_section():
    m = _mesh(4)
    s = zero_surface(m, _nodal(m, 1, sphere), None, 1)
    s.section = None
    assert section_curvature(s)["section_mean_abs_mean_curvature"] is None


@pytest.mark.parametrize("preset", ["torus3-unknot", "torus3-unknot-smooth"])
def test_unknot_membrane_in_the_3torus_is_flat(preset):
    """Paper Fig. 10: the membrane of the unknot tube (R 0.25) in T³ is flat (exact H = 0). Both
    estimates stay below 4 % of the tube circle's curvature 1/R = 4 (the old vertex cotan value
    on the gmsh membrane was 0.34)."""
    from flatbundle.core.app.source_spec import open_source

    pipe = open_source(preset, "coarse").pipeline()
    k = surface_curvature(pipe.surface(pipe.default_class, 1, 2, 0))
    assert k["mean_abs_mean_curvature"] < 0.1
    assert k["section_mean_abs_mean_curvature"] < 0.16
