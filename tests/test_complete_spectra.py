"""Complete, deterministic spectra (issue 8): every copy of a repeated eigenvalue is returned,
whatever k and the BLAS thread count, against the exact spectra of the Poincaré sphere
(S³/I*: 0, then 168 = 12·14 with multiplicity 13, then 440 = 20·22) and the flat 3-torus
(4π²|n|²: multiplicities 1, 6, 12, 8, 6, 24)."""

from __future__ import annotations

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from flatbundle.core.app.source_spec import open_source
from flatbundle.core.manifolds.catalog import glued_manifold
from flatbundle.core.stages.spectrum.spectrum import CLUSTER_RTOL, SpectralProblem, compute_spectrum


def clusters(vals: np.ndarray, rtol: float) -> list[int]:
    """Sizes of the groups of eigenvalues within rtol of each other (relative to the group)."""
    sizes, start = [], 0
    for i in range(1, len(vals) + 1):
        if i == len(vals) or vals[i] - vals[start] > rtol * max(abs(vals[start]), 1.0):
            sizes.append(i - start)
            start = i
    return sizes


@pytest.fixture(scope="module")
def poincare():
    return glued_manifold("poincare-sphere")


@pytest.fixture(scope="module")
def poincare_reference(poincare):
    return compute_spectrum(poincare, order=2, k=20).eigenvalues


def test_poincare_sphere_168_with_multiplicity_13(poincare_reference):
    vals = poincare_reference
    assert abs(vals[0]) < 1e-8
    np.testing.assert_allclose(vals[1:14], 168.0, rtol=2e-3)
    assert vals[14] > 400  # the next eigenvalue is 440 (l = 20)


@pytest.mark.parametrize("k", [2, 4, 7, 10, 14])
@pytest.mark.parametrize("threads", [1, 2])
def test_every_copy_at_every_k_and_thread_count(poincare, poincare_reference, k, threads):
    """With k cutting through a discrete cluster of 168, all its copies come back, and the
    values equal the k = 20 reference (1e-10) with 1 and 2 BLAS threads."""
    with threadpool_limits(limits=threads):
        vals = compute_spectrum(poincare, order=2, k=k).eigenvalues
    assert len(vals) >= k
    ref = poincare_reference
    np.testing.assert_allclose(vals, ref[: len(vals)], rtol=1e-10, atol=1e-8)
    last = vals[-1]
    tol = CLUSTER_RTOL * max(abs(last), 1.0) * 100
    copies_in_ref = int(np.sum(np.abs(ref - last) <= tol))
    assert int(np.sum(np.abs(vals - last) <= tol)) == copies_in_ref


@pytest.mark.parametrize("order, cells, rtol", [(1, 20, 0.15), (2, 8, 0.04)])
def test_torus_multiplicities(order, cells, rtol):
    """Trivial bundle on the unit 3-torus: clusters of sizes 1, 6, 12, 8 at 4π²·(0, 1, 2, 3).
    The Kuhn grid keeps only the axis permutations and x -> -x, so 12 splits into 6 + 6 and 8
    into 6 + 2 (the diagonal pair ±(1,1,1) is off most): measured max errors 0.29 (P1) and
    0.062 (P2) at 12 and 6 cells per axis, 0.095 and 0.022 at the 20 and 8 used here."""
    mesh = glued_manifold("torus3", cells)
    vals = compute_spectrum(mesh, order=order, k=27).eigenvalues
    exact = 4 * np.pi**2 * np.array([0] + [1] * 6 + [2] * 12 + [3] * 8)
    err = np.abs(vals[:27] - exact) / np.maximum(exact, 1.0)
    assert err.max() < rtol
    groups = np.round(vals[:27] / (4 * np.pi**2)).astype(int)
    assert [int(np.sum(groups == j)) for j in range(4)] == [1, 6, 12, 8]
    assert vals[-1] - vals[26] <= CLUSTER_RTOL * (vals[26] + 1)  # beyond k: copies only


def test_torus_results_agree_with_one_and_two_threads():
    mesh = open_source("torus3", "preview").domain.mesh
    out = []
    for threads in (1, 2):
        with threadpool_limits(limits=threads):
            out.append(compute_spectrum(mesh, order=2, k=9).eigenvalues)
    assert len(out[0]) == len(out[1])
    np.testing.assert_allclose(out[0], out[1], rtol=1e-10, atol=1e-8)


def test_larger_k_reuses_the_factorization(poincare):
    prob = SpectralProblem(poincare, order=1)
    a = prob.lowest(3)
    fact = prob._fact
    b = prob.lowest(12)
    assert prob._fact is fact  # not refactored
    np.testing.assert_allclose(b.eigenvalues[: len(a.eigenvalues)], a.eigenvalues, rtol=1e-10,
                               atol=1e-8)
    c = prob.lowest(2)  # already computed: sliced, with its cluster complete
    assert len(c.eigenvalues) >= 2 and prob._fact is fact


def test_k_beyond_the_dofs_says_the_maximum():
    from flatbundle.core.mesh.structured import box_mesh

    prob = SpectralProblem(box_mesh(9), order=1)
    with pytest.raises(ValueError, match=r"at most 998 \(1000 degrees of freedom"):
        prob.lowest(100000)
