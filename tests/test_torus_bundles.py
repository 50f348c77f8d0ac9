"""The flat 3-torus of side L end to end (issue 5): the 8 real line bundles, named by the
axis loops through the topology stage, have the spectra 4π²|k + h/2|²/L² (h ∈ {0,1}³), with
the expected convergence rates of P1 (2) and P2 (4)."""

import itertools

import numpy as np
import pytest

from flatbundle.core.app.pipeline import Pipeline
from flatbundle.core.manifolds.platycosms import platycosm
from flatbundle.core.stages.topology.naming import holonomy_for_flips, loop_holonomies

L = 2.0


def exact(h, k=6):
    lat = np.array(list(itertools.product(range(-3, 4), repeat=3)), float)
    return np.sort(4 * np.pi**2 * ((lat + 0.5 * np.asarray(h)) ** 2).sum(1) / L**2)[:k]


def axis_loops():
    """Straight lines across the box along x, y, z at generic offsets, ends glued."""
    t = np.array([1e-3, 1 - 1e-3]) * L
    off = np.array([0.13, 0.11]) * L
    return [(np.stack([t, np.full(2, off[0]), np.full(2, off[1])], 1), False),
            (np.stack([np.full(2, off[0]), t, np.full(2, off[1])], 1), False),
            (np.stack([np.full(2, off[0]), np.full(2, off[1]), t], 1), False)]


def pipeline(n):
    pipe = Pipeline(platycosm("torus3", n, size=L))
    H = loop_holonomies(pipe.mesh, pipe.topology.z2_cocycles, axis_loops())
    return pipe, H


def test_eight_bundles_named_by_axis_loops():
    pipe, H = pipeline(6)
    assert pipe.topology.n_z2 == 3 and pipe.topology.h1_rank == 3
    for h in itertools.product((0, 1), repeat=3):
        coeff = holonomy_for_flips(H, [j for j in range(3) if h[j]])
        lam = pipe.spectrum(coeff, order=2, k=6).eigenvalues[:6]
        want = exact(h)
        np.testing.assert_allclose(lam[1:] if not any(h) else lam,
                                   want[1:] if not any(h) else want, rtol=1e-2)
        if not any(h):
            assert abs(lam[0]) < 1e-8


@pytest.mark.parametrize("order, sizes, rate", [(1, (4, 8), 2.0), (2, (3, 6), 4.0)])
def test_convergence_rates(order, sizes, rate):
    h = (1, 0, 1)
    errs = []
    for n in sizes:
        pipe, H = pipeline(n)
        coeff = holonomy_for_flips(H, [0, 2])
        lam = pipe.spectrum(coeff, order=order, k=1).eigenvalues[0]
        errs.append(abs(lam - exact(h, 1)[0]) / exact(h, 1)[0])
    observed = np.log2(errs[0] / errs[1])
    assert observed == pytest.approx(rate, abs=0.5), errs
