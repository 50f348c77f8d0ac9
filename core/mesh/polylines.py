"""A polyline parametrized by arc length (the curve families' resampling, loops' sampling)."""

from __future__ import annotations

import numpy as np

__all__ = ["arc_length", "at_arc_length"]


def arc_length(points: np.ndarray, closed: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """``(q, s)``: the polyline's points (n,3), the first repeated at the end when ``closed``,
    and the arc length s_i = Σ_{j<i} |q_{j+1} − q_j| at each (s_0 = 0, s_{-1} = its length)."""
    q = np.asarray(points, dtype=np.float64)
    if closed:
        q = np.vstack([q, q[:1]])
    seg = np.linalg.norm(np.diff(q, axis=0), axis=1)
    return q, np.concatenate([[0.0], np.cumsum(seg)])


def at_arc_length(q: np.ndarray, s: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(len(t), 3) points of the polyline ``(q, s)`` (:func:`arc_length`) at arc lengths t,
    linear between its points."""
    return np.stack([np.interp(t, s, q[:, d]) for d in range(3)], axis=1)
