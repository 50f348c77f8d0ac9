"""Classes named by loops (issue 3): the Hopf link's real bundles by component, on the committed
fixture mesh; the Z2 solver against brute force."""

import itertools
from pathlib import Path

import numpy as np
import pytest

from flatbundle.core.app import presets as ps
from flatbundle.core.app.pipeline import Pipeline
from flatbundle.core.mesh.tetmesh import TetMesh
from flatbundle.core.meshing import knots as kn
from flatbundle.core.stages.topology.naming import (
    NamingError,
    class_name,
    holonomy_for_flips,
    loop_holonomies,
    solve_gf2,
)

FIX = Path(__file__).parent / "fixtures"


def test_solve_gf2_matches_brute_force():
    rng = np.random.default_rng(1)
    for _ in range(30):
        a = rng.integers(0, 2, (3, 4)).astype(np.uint8)
        b = rng.integers(0, 2, 3).astype(np.uint8)
        x = solve_gf2(a, b)
        brute = [np.array(v) for v in itertools.product((0, 1), repeat=4)
                 if np.array_equal(a.astype(int) @ v % 2, b)]
        assert (x is None) == (not brute)
        if x is not None:
            assert np.array_equal(a.astype(int) @ x % 2, b)


def test_dependent_loops_are_refused():
    H = np.array([[1, 1]], np.uint8)  # both loops see the same generator
    with pytest.raises(NamingError, match="not independent"):
        holonomy_for_flips(H, [0])


@pytest.fixture(scope="module")
def hopf():
    with np.load(FIX / "hopf-link.npz") as z:
        mesh = TetMesh.from_arrays(z["points"], z["tets"])
    p = ps.load_preset("hopf-link")
    curves = ps.preset_curves(p.domain)
    loops = kn.meridians(curves, p.domain["tube_radius"])
    return mesh, loops, list(p.domain["names"])


def test_hopf_link_classes_named_by_component(hopf):
    mesh, loops, names = hopf
    pipe = Pipeline(mesh)
    assert pipe.topology.h1_rank == 2 and pipe.topology.n_z2 == 2  # 4 real bundles
    H = loop_holonomies(mesh, pipe.topology.z2_cocycles, loops)
    assert round(abs(np.linalg.det(H.astype(float)))) % 2 == 1  # meridians generate H_1
    seen = {}
    for flips in ([0], [1], [0, 1]):
        h = holonomy_for_flips(H, flips)
        name = class_name(H, h, names)
        assert name == "flip around " + ", ".join(names[j] for j in flips)
        res = pipe.run(h, order=1, k=3)
        topo = res.surface.topology()
        assert topo["watertight"] and topo["boundary_on_dM"] and topo["components"] >= 1
        assert res.eigenvalues[0] > 0
        seen[name] = topo
    assert len(seen) == 3
    # flipping around one component: the spanning disc of that component, pierced once by
    # the other one — an annulus with a boundary loop on each tube
    one = seen["flip around A"]
    assert one["euler_characteristic"] == 0 and one["boundary_loops"] == 2 and one["orientable"]


@pytest.mark.parametrize("name, chi, orientable", [
    ("trefoil", 0, False),  # Fig. 4 left: a band with three half-twists (Möbius-like)
    ("trefoil-elongated", -1, True),  # Fig. 4 right: a genus-1 Seifert surface
])
def test_trefoil_surfaces_reproduce_fig4(name, chi, orientable):
    with np.load(FIX / f"{name}.npz") as z:
        mesh = TetMesh.from_arrays(z["points"], z["tets"])
    res = Pipeline(mesh).run([1], order=1, k=2)
    topo = res.surface.topology()
    assert topo["boundary_loops"] == 1 and topo["components"] == 1
    assert topo["euler_characteristic"] == chi and topo["orientable"] == orientable
    assert topo["watertight"] and topo["boundary_on_dM"]
    if orientable:
        assert topo["genus"] == 1
    else:
        assert topo["crosscaps"] == 2 - chi - 1


@pytest.mark.parametrize("name, chi, loops", [
    ("unknot", 1, 1),  # Fig. 4 top: roomy box, the inner membrane (a disc in the hole)
    ("unknot-outer", 0, 2),  # tight box, thin torus: the outer membrane (annulus to the walls)
])
def test_unknot_inner_and_outer_membranes(name, chi, loops):
    with np.load(FIX / f"{name}.npz") as z:
        mesh = TetMesh.from_arrays(z["points"], z["tets"])
    surf = Pipeline(mesh).run([1], order=1, k=2).surface
    topo = surf.topology()
    assert (topo["euler_characteristic"], topo["boundary_loops"]) == (chi, loops)
    assert topo["watertight"] and topo["boundary_on_dM"] and topo["orientable"]
    radial = np.linalg.norm(surf.vertices[:, :2], axis=1)
    p = ps.load_preset(name)
    R, r = p.domain["curve_params"]["radius"], p.domain["tube_radius"]
    if loops == 1:
        assert radial.max() < R  # inside the hole of the torus
    else:
        assert radial.min() > R and radial.max() > R + r + 0.5 * p.domain["margin_abs"]


def test_integer_inverse_exact_on_unimodular_and_refuses_others():
    from flatbundle.core.stages.topology.naming import integer_inverse

    rng = np.random.default_rng(3)
    for _ in range(20):  # products of elementary matrices: unimodular, entries grow
        a = np.eye(3, dtype=np.int64)
        for _ in range(6):
            i, j = rng.choice(3, 2, replace=False)
            e = np.eye(3, dtype=np.int64)
            e[i, j] = rng.integers(-3, 4)
            a = a @ e
        x = integer_inverse(a)
        assert x is not None and np.array_equal(x @ a, np.eye(3, dtype=np.int64))
    assert integer_inverse(np.array([[2, 0], [0, 1]])) is None  # det 2: not over Z
    assert integer_inverse(np.array([[1, 2], [2, 4]])) is None  # singular


def test_integer_dual_basis_of_hopf_meridians(hopf):
    """c'_j has period δ_jl around meridian l, and reduces mod 2 to the Z2 dual basis."""
    from flatbundle.core.stages.topology.loops import loop_holonomy
    from flatbundle.core.stages.topology.naming import (
        dual_basis,
        integer_dual_basis,
        integer_loop_holonomies,
    )

    mesh, loops, _ = hopf
    topo = Pipeline(mesh).topology
    H = integer_loop_holonomies(mesh, topo.integer_cocycles, loops)
    assert abs(round(np.linalg.det(H.astype(float)))) == 1  # meridians: a Z-basis of H_1
    c = integer_dual_basis(topo.integer_cocycles, H)
    assert c is not None and c.dtype == np.int64
    assert np.array_equal(integer_loop_holonomies(mesh, c, loops), np.eye(2, dtype=np.int64))
    z2 = dual_basis(topo.z2_cocycles, loop_holonomies(mesh, topo.z2_cocycles, loops))
    for lp in topo.z2_loops:  # same Z2 classes: equal holonomy around a basis of H_1(M; Z2)
        assert np.array_equal(loop_holonomy(mesh, c % 2, lp), loop_holonomy(mesh, z2, lp))
    assert integer_dual_basis(topo.integer_cocycles, H[:, :1]) is None  # one loop: no basis


def test_noise_does_not_move_the_cut_topology():
    """Paper Fig. 8: 25 % random normal noise on the solid torus' surface (committed fTetWild
    fixture) still gives one disc cutting the tube, with λ0 close to the clean solid's."""
    res = {}
    for name in ("solid-torus", "solid-torus-noisy"):
        with np.load(FIX / f"{name}.npz") as z:
            mesh = TetMesh.from_arrays(z["points"], z["tets"])
        out = Pipeline(mesh).run([1], order=1, k=2)
        topo = out.surface.topology()
        assert (topo["euler_characteristic"], topo["boundary_loops"]) == (1, 1)
        assert topo["watertight"] and topo["boundary_on_dM"] and topo["components"] == 1
        res[name] = (out.eigenvalues[0], topo["area"])
    (l0, a0), (l1, a1) = res["solid-torus"], res["solid-torus-noisy"]
    assert abs(l1 - l0) / l0 < 0.15 and abs(a1 - a0) / a0 < 0.2


def test_every_generator_name_in_flip_counts_when_the_basis_is_not_dual():
    """Three loops A, B, C around two generators (γ1 flips A, C; γ2 flips B, C): the basis is
    not dual, and ``flip=[both generator names]`` is γ1 + γ2, not γ1 alone."""
    from flatbundle.core.stages.topology.naming import ClassBasis

    H = np.array([[1, 0, 1], [0, 1, 1]], dtype=np.uint8)
    names = tuple(class_name(H, list(r), ["A", "B", "C"]) for r in np.eye(2, dtype=int))
    basis = ClassBasis(np.zeros((2, 5), np.uint8), names, ("A", "B", "C"), ((), (), ()), H,
                       False)
    assert names == ("flip around A, C", "flip around B, C")
    assert basis.vector(flip=list(names)) == (1, 1)
    assert basis.vector(flip=[names[1]]) == (0, 1)
    assert basis.vector(flip=[names[0], "A", "B"]) == (0, 1)  # γ1 + (flip A, B) = γ1 + γ1 + γ2
    assert basis.name_of(basis.vector(flip=list(names))) == "flip around A, B"


def test_one_gf2_elimination_serves_the_topology_and_the_names():
    """naming's solve_gf2 is the topology stage's (one elimination, reduction.rref_gf2); the
    echelon form of a rank-deficient matrix has rank-many pivots and the same row space."""
    from flatbundle.core.stages.topology import naming, reduction

    assert naming.solve_gf2 is reduction.solve_gf2
    rng = np.random.default_rng(3)
    for _ in range(20):
        a = (rng.integers(0, 2, (4, 3)) @ rng.integers(0, 2, (3, 6))) % 2  # rank ≤ 3
        rows, piv = reduction.rref_gf2(a)
        rank = piv.size
        assert not rows[rank:].any()
        assert np.array_equal(rows[:rank, piv], np.eye(rank, dtype=np.uint8))
        for x in itertools.product([0, 1], repeat=4):  # every combination of a's rows ...
            v = (np.array(x) @ a) % 2
            assert reduction.solve_gf2(rows[:rank].T, v) is not None  # ... is one of rows'


def test_flip_names_on_a_domain_whose_basis_is_not_dual():
    """The 3-torus with a fourth named loop d (the diagonal x + y): four loops around three
    generators, so the basis is the topology's, named by the loops each flips around, and
    ``--flip "flip around z","flip around x, d"`` is the sum of both generators."""
    import dataclasses

    from flatbundle.core.manifolds.catalog import glued_domain

    dom = glued_domain("torus3", "coarse")
    diagonal = (np.array([[0.001, 0.001, 0.37], [0.999, 0.999, 0.37]]), False)
    dom = dataclasses.replace(dom, loops=[*dom.loops, diagonal],
                              component_names=[*dom.component_names, "d"])
    pipe = Pipeline(dom)
    names = pipe.generator_names
    assert not pipe.basis.dual and names == ["flip around z", "flip around x, d",
                                             "flip around y, d"]
    h = pipe.resolve(flip=names[:2])
    assert h == (1, 1, 0) and pipe.class_name(h) == "flip around x, z, d"
    assert pipe.resolve(flip=names) == (1, 1, 1) == pipe.resolve(flip=["x", "y", "z"])
