"""End to end on a box minus a solid torus (issue 2, 'Must show'), deterministic geometry."""

import numpy as np
import pytest

from flatbundle.core.app.pipeline import Cancelled, Pipeline, run_pipeline
from flatbundle.core.mesh.structured import box_mesh, carve_cells, square_ring_cells


@pytest.fixture(scope="module")
def ring():
    return carve_cells(box_mesh(9), 9, square_ring_cells(2, 6, 4))


@pytest.mark.parametrize("order", [1, 2])
def test_box_minus_solid_torus(ring, order):
    pipe = Pipeline(ring)
    assert pipe.topology.h1_rank == 1 and pipe.topology.n_z2 == 1
    triv = pipe.spectrum([0], order, 4).eigenvalues
    twisted = pipe.run([1], order, k=4)
    assert abs(triv[0]) < 1e-8 and triv[1] > 0.5
    assert twisted.eigenvalues[0] > 0.5
    # interlacing-free sanity: the twisted ground state lies below the trivial second level
    assert twisted.eigenvalues[0] < triv[1] * 4
    topo = twisted.surface.topology()
    assert topo["components"] == 1
    assert topo["euler_characteristic"] in (0, 1)  # a disc spanning the ring, or an annulus
    assert topo["watertight"] and topo["boundary_on_dM"]
    assert topo["boundary_loops"] >= 1 and topo["orientable"]
    rep = twisted.report()
    assert rep["topology"]["h1"]["rank"] == 1 and rep["surface"]["area"] > 0


def test_deterministic(ring):
    a = run_pipeline(ring, [1], k=5).eigenvalues
    b = run_pipeline(ring, [1], k=5).eigenvalues
    assert np.array_equal(a, b)


def test_cancel_raises_before_work(ring):
    with pytest.raises(Cancelled):
        run_pipeline(ring, [1], cancel=lambda: True)


def test_progress_reports_stages(ring):
    seen = []
    run_pipeline(ring, [1], k=3, progress=lambda s, f: seen.append(s))
    assert seen[0] == "topology" and "spectrum" in seen and seen[-1] == "done"


def test_throttled_progress_passes_stages_and_at_most_ten_fractions_a_second():
    """core.progress.throttled (the child's progress lines): every new stage passes, the first
    fraction of a stage at once, later ones only when larger and at most 10 per second; a
    fraction that does not grow never passes (monotone)."""
    from flatbundle.core.progress import throttled

    now = [0.0]
    out: list[tuple[str, float]] = []
    report = throttled(lambda s, f: out.append((s, f)), clock=lambda: now[0])
    report("meshing", 0.0)
    report("spectrum", 0.0)
    for i in range(1, 100):  # 99 fractions in 0.99 s
        now[0] = 0.01 * i
        report("spectrum", i / 100)
    report("spectrum", 0.5)  # smaller: dropped
    report("surface", 0.0)
    report("done", 1.0)
    fracs = [f for s, f in out if s == "spectrum" and f > 0]
    assert out[:2] == [("meshing", 0.0), ("spectrum", 0.0)] and fracs[0] == 0.01
    assert 9 <= len(fracs) <= 11 and fracs == sorted(set(fracs))
    assert out[-2:] == [("surface", 0.0), ("done", 1.0)]


def test_zero_sets_are_extracted_once_per_class_order_eigen_and_vector(ring, monkeypatch):
    """Pipeline.surface extracts a zero surface once per (class, order, eigen index) while the
    eigenvector is the same; another eigen index or order is another surface; the cached one
    is read-only (callers share it) and equals a fresh extraction of the current vector; a
    character's real section is cached the same way and dropped with the character."""
    from flatbundle.core.stages.surfaces import zeroset

    calls = []
    real = zeroset.zero_surface
    monkeypatch.setattr(zeroset, "zero_surface",
                        lambda *a, **kw: calls.append(kw.get("order")) or real(*a, **kw))
    pipe = Pipeline(ring)
    s1 = pipe.surface((1,), 1, 4, 0)
    assert pipe.surface((1,), 1, 4, 0) is s1 and pipe.surface((1,), 1, 3, 0) is s1
    assert calls == [1]
    with pytest.raises(ValueError, match="read-only"):
        s1.vertices[0, 0] = 7.0
    s2 = pipe.surface((1,), 1, 4, 1)
    s3 = pipe.surface((1,), 2, 4, 0)
    assert calls == [1, 1, 2] and s2 is not s1 and s3 is not s1
    vec = pipe.spectrum((1,), 1, 4).eigenvectors[:, 0]
    fresh = real(pipe.mesh, vec, pipe.bundle((1,)).psi(1), order=1)
    top = {k: v for k, v in s1.topology().items() if k != "crossings"}
    assert np.array_equal(s1.vertices, fresh.vertices) and top == fresh.topology()
    assert s1.topology()["crossings"]["moved_nodes"] == 0  # nothing near-singular here
    # a new vector under the same key (as a larger k may give) is extracted again
    pipe._zero_sets[((1,), 1, 0, "resolve")] = (vec + 1.0, s1)
    assert pipe.surface((1,), 1, 4, 0) is not s1 and calls == [1, 1, 2, 1]
    c = pipe.character_section([0.5], None, 1, 4, 0)
    assert pipe.character_section([0.5], None, 1, 4, 0).surface is c.surface
    assert len(calls) == 5
    pipe.forget_character([0.5])
    assert not any(key[0][0] == "character" for key in pipe._zero_sets)
