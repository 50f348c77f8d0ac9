"""Riemannian metrics in model coordinates, evaluated at quadrature points.

A metric is a field ``G(x)`` of symmetric positive definite 3x3 matrices; the FEM (paper §7)
integrates ``∇φ_i^T G^{-1} ∇φ_j sqrt(det G) dx`` and ``φ_i φ_j sqrt(det G) dx``.

* ``euclidean``: G = I.
* ``hyperbolic-klein``: the Klein (projective) model of hyperbolic space of curvature -1/R^2 in
  the ball |x| < R: G = I/(1-r²) + x xᵀ/(1-r²)² with x scaled by 1/R (then times R²).
* ``spherical-gnomonic``: the gnomonic (central) projection of the round 3-sphere of radius R
  onto the tangent space at its north pole: G = I/(1+r²) - x xᵀ/(1+r²)² (scaled likewise).

Both projective models make geodesics straight lines, so a regular dodecahedron with flat faces
and linear face pairings is a fundamental domain in them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Metric:
    """A metric field; ``tensor(x)`` maps points (..., 3) to matrices (..., 3, 3)."""

    name: str = "euclidean"
    params: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        """The rule for the named metrics (:data:`METRIC_NAMES`; a subclass with its own
        ``tensor`` may use other names): euclidean takes no parameter, the others at most one,
        a radius R that is finite and positive (a NaN would reach every matrix as a
        warning)."""
        if self.name not in METRIC_NAMES:
            return
        most = 0 if self.name == "euclidean" else 1
        if len(self.params) > most:
            raise ValueError(f"the {self.name} metric takes {most} parameter(s), got "
                             f"{len(self.params)}: {list(self.params)}")
        bad = [p for p in self.params if not (np.isfinite(p) and p > 0)]
        if bad:
            raise ValueError(f"the {self.name} metric's radius must be a finite positive "
                             f"number, got {bad[0]}")

    @property
    def is_euclidean(self) -> bool:
        return self.name == "euclidean"

    def distance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Geodesic distance between points (..., 3) and (..., 3), in units of R (straight
        segments are geodesics in all three models, so this is an edge's length / R). With
        w = |x - y|² and c = |x × y|² (x, y scaled by 1/R): hyperbolic sinh d =
        √(w - c) / √((1-|x|²)(1-|y|²)), spherical tan d = √(w + c) / (1 + x·y)."""
        R = self.params[0] if self.params else 1.0
        x = np.asarray(x, np.float64) / R
        y = np.asarray(y, np.float64) / R
        w = np.einsum("...i,...i->...", x - y, x - y)
        if self.name == "euclidean":
            return np.sqrt(w)
        xy = np.cross(x, y)
        c = np.einsum("...i,...i->...", xy, xy)
        if self.name == "hyperbolic-klein":
            den = (1 - np.einsum("...i,...i->...", x, x)) * (1 - np.einsum("...i,...i->...", y, y))
            return np.arcsinh(np.sqrt(np.clip(w - c, 0, None) / np.clip(den, 1e-300, None)))
        if self.name == "spherical-gnomonic":
            return np.arctan2(np.sqrt(w + c), 1 + np.einsum("...i,...i->...", x, y))
        raise ValueError(f"no geodesic distance for the metric {self.name!r}")

    def tensor(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        eye = np.broadcast_to(np.eye(3), x.shape[:-1] + (3, 3))
        if self.name == "euclidean":
            return np.array(eye)
        R = self.params[0] if self.params else 1.0
        y = x / R
        r2 = np.einsum("...i,...i->...", y, y)[..., None, None]
        outer = y[..., :, None] * y[..., None, :]
        if self.name == "hyperbolic-klein":
            if np.any(r2 >= 1.0):
                raise ValueError("point outside the Klein ball: |x| must be < R")
            return R**2 * (eye / (1.0 - r2) + outer / (1.0 - r2) ** 2)
        if self.name == "spherical-gnomonic":
            return R**2 * (eye / (1.0 + r2) - outer / (1.0 + r2) ** 2)
        raise ValueError(f"unknown metric {self.name!r}")


#: the metrics a :class:`Metric` can be
METRIC_NAMES = ("euclidean", "hyperbolic-klein", "spherical-gnomonic")
EUCLIDEAN = Metric()


def hyperbolic_klein(radius: float = 1.0) -> Metric:
    """Hyperbolic metric of curvature -1/radius² in the Klein model (ball of that radius)."""
    return Metric("hyperbolic-klein", (float(radius),))


def spherical_gnomonic(radius: float = 1.0) -> Metric:
    """Round metric of the sphere of the given radius in gnomonic coordinates."""
    return Metric("spherical-gnomonic", (float(radius),))


def metric_from_spec(name: str, params: list[float] | tuple[float, ...] = ()) -> Metric:
    """Rebuild a metric from its serialized ``name`` and ``params`` (as stored in .npz)."""
    if name not in METRIC_NAMES:
        raise ValueError(f"unknown metric {name!r}; use {', '.join(METRIC_NAMES)}")
    return Metric(name, tuple(float(p) for p in params))
