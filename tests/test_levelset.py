"""Level-set carving (core/manifolds/levelset.py) against independent truth: the complement's
volume converges to 1 − 2π²Rr² at second order, the carved surface's vertices lie on the tube,
the result is a conforming manifold (check_manifold), and the topology equals the staircase
carving's: H_1 of the Seifert–Weber space minus an unknot is Z ⊕ (Z5)³, of T³ minus it Z⁴."""

from __future__ import annotations

import numpy as np
import pytest

from flatbundle.core.manifolds.levelset import carve_levelset, tube_distance
from flatbundle.core.mesh.structured import box_mesh
from flatbundle.core.mesh.tetmesh import MeshError


def circle(R: float, c=(0.5, 0.5, 0.5), n: int = 256) -> np.ndarray:
    phi = 2 * np.pi * np.arange(n) / n
    return np.stack([c[0] + R * np.cos(phi), c[1] + R * np.sin(phi), np.full(n, c[2])], 1)


def test_tube_distance_is_signed_and_feet_on_surface():
    sdf = tube_distance([circle(0.25)], 0.1)
    x = np.array([[0.75, 0.5, 0.5], [0.75, 0.5, 0.7], [0.5, 0.5, 0.5]])
    f, foot = sdf(x)
    assert f == pytest.approx([-0.1, 0.1, 0.15], abs=1e-4)
    assert np.abs(sdf(foot[1:])[0]).max() < 1e-9


def test_box_minus_tube_volume_converges_and_surface_is_smooth():
    R, r = 0.25, 0.09
    exact = 1 - 2 * np.pi ** 2 * R * r ** 2
    sdf = tube_distance([circle(R)], r)
    err = []
    for n in (12, 24):
        info: dict = {}
        m = carve_levelset(box_mesh(n), sdf, info=info)
        m.check_manifold()
        assert m.n_boundary_components == 2 and m.n_components == 1
        assert info["cut"] > 0 and info["new_tets"] > 0
        err.append(abs(m.euclidean_volumes.sum() - exact))
        P = m.points[np.unique(m.boundary_faces)]
        tube = P[~((P < 1e-9) | (P > 1 - 1e-9)).any(1)]  # boundary vertices off the box
        assert np.abs(sdf(tube)[0]).max() < 1e-3 * r  # on the tube surface
    assert err[1] < 0.35 * err[0]  # second order: 1/4 per halving of h
    with pytest.raises(MeshError, match="no mesh vertex"):
        carve_levelset(box_mesh(4), tube_distance([circle(0.25, (0.5, 0.5, 0.6))], 1e-3))


def test_smooth_carving_has_the_staircase_topology():
    from flatbundle.core.manifolds.carving import carved_dodecahedral
    from flatbundle.core.manifolds.platycosms import platycosm
    from flatbundle.core.stages.topology.homology import compute_topology

    m, _ = carved_dodecahedral("seifert-weber", 4, method="smooth")
    assert m.glued and m.n_boundary_components == 1
    t = compute_topology(m)
    assert (t.h1_rank, tuple(t.h1_torsion), t.n_z2) == (1, (5, 5, 5), 1)
    stair, _ = carved_dodecahedral("seifert-weber", 6, method="staircase")
    ts = compute_topology(stair)
    assert (ts.h1_rank, tuple(ts.h1_torsion)) == (t.h1_rank, tuple(t.h1_torsion))
    # T³ minus an off-centre unknot tube: H_1 = Z⁴ (three torus cycles and the meridian)
    t3 = carve_levelset(platycosm("torus3", 8), tube_distance([circle(0.2, (0.4, 0.5, 0.7))],
                                                              0.09))
    t = compute_topology(t3)
    assert (t.h1_rank, tuple(t.h1_torsion), t.n_z2) == (4, (), 4)
    with pytest.raises(MeshError, match="glued face"):
        carve_levelset(platycosm("torus3", 8), tube_distance([circle(0.2, (0.5, 0.5, 0.97))],
                                                             0.09))
