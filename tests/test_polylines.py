"""One arc-length parametrization of a polyline (core/mesh/polylines.py), used by the curve
families' resampling and by the loops' sampling (issue 22)."""

import numpy as np

from flatbundle.core.mesh import polylines
from flatbundle.core.meshing import curves
from flatbundle.core.stages.topology import loops


def test_curves_and_loops_sample_by_the_one_parametrization():
    assert curves.arc_length is polylines.arc_length is loops.arc_length
    assert curves.at_arc_length is polylines.at_arc_length is loops.at_arc_length


def test_a_square_by_arc_length():
    sq = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0]], dtype=float)
    q, s = polylines.arc_length(sq)
    assert np.array_equal(q[-1], sq[0]) and np.array_equal(s, [0, 2, 4, 6, 8])
    q_open, s_open = polylines.arc_length(sq, closed=False)
    assert len(q_open) == 4 and s_open[-1] == 6
    pts = polylines.at_arc_length(q, s, np.array([1.0, 3.0, 7.0]))
    assert np.allclose(pts, [[1, 0, 0], [2, 1, 0], [0, 1, 0]])
    r = curves.resample_closed(np.vstack([sq, sq[:1], sq[:1]]), 8)  # repeated points dropped
    assert np.allclose(np.linalg.norm(np.diff(np.vstack([r, r[:1]]), axis=0), axis=1), 1.0)
