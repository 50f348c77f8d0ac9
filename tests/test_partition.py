"""The MPI backend's pure-numpy parts (no PETSc needed): the Morton partition and the real
2n form of complex element matrices."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from flatbundle.core.mesh.structured import box_mesh
from flatbundle.core.parallel.partition import morton_codes, partition
from flatbundle.core.parallel.slepc_solver import _real_form
from flatbundle.core.stages.spectrum.fem import assemble, element_matrices, tet_dofs


def test_morton_codes_order_the_octants():
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], dtype=float)
    S = 0x1249249249249249  # every third bit: x = 2^21 - 1 spread out
    assert morton_codes(pts).tolist() == [0, S, 2 * S, 4 * S, 7 * S]
    assert 7 * S == 2**63 - 1


@pytest.mark.parametrize("size", [1, 2, 3, 7])
@pytest.mark.parametrize("order", [1, 2])
def test_partition_owns_every_dof_once_and_assembles_the_serial_matrix(size, order):
    mesh = box_mesh(5)
    dofs, n = tet_dofs(mesh, order)
    part = partition(mesh.corners.mean(axis=1), dofs, n, size)
    assert sorted(part.order.tolist()) == list(range(mesh.n_tets))
    assert np.array_equal(np.sort(part.perm), np.arange(n))
    assert np.array_equal(part.perm[part.perm_inv], np.arange(n))
    assert part.dof_start[0] == 0 and part.dof_start[-1] == n
    assert np.all(np.diff(part.dof_start) >= 0)
    # owned rows from the touching tets reproduce the serial matrix row for row
    A = assemble(mesh, order=order).A.tocsr()
    P = A[part.perm][:, part.perm].tocsr()
    K, _ = element_matrices(mesh, order)
    for r in range(size):
        lo, hi = part.dof_start[r], part.dof_start[r + 1]
        sel = part.touching(dofs, r)
        loc = part.perm_inv[dofs[sel]]
        p = loc.shape[1]
        rows = np.repeat(loc, p, axis=1).ravel()
        cols = np.tile(loc, (1, p)).ravel()
        keep = (rows >= lo) & (rows < hi)
        mine = sp.csr_matrix((K[sel].ravel()[keep], (rows[keep] - lo, cols[keep])),
                             shape=(hi - lo, n))
        assert abs(mine - P[lo:hi]).max() < 1e-12


def test_real_form_doubles_the_spectrum_of_a_hermitian_matrix():
    rng = np.random.default_rng(3)
    X = rng.standard_normal((2, 5, 5)) + 1j * rng.standard_normal((2, 5, 5))
    H = X @ X.conj().transpose(0, 2, 1)  # Hermitian
    R = _real_form(H)
    assert np.allclose(R, R.transpose(0, 2, 1))
    for h, r in zip(H, R, strict=True):
        lam = np.linalg.eigvalsh(h)
        assert np.allclose(np.linalg.eigvalsh(r), np.repeat(lam, 2))
    z = rng.standard_normal(5) + 1j * rng.standard_normal(5)
    x = np.stack([z.real, z.imag], axis=1).ravel()  # (u_b, v_b) at (2b, 2b+1)
    y = R[0] @ x
    assert np.allclose(y[0::2] + 1j * y[1::2], H[0] @ z)
