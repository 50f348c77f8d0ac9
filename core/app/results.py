"""What the pipeline hands out: one run's results (:class:`PipelineResult`, whose
:meth:`~PipelineResult.report` is the JSON summary), a character's eigenfunction and zero set
(:class:`CharacterSection`), and the loops a class flips around (:func:`flipped_loops`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..mesh.tetmesh import TetMesh
from ..stages.bundle.bundle import Bundle
from ..stages.topology.naming import ClassBasis

if TYPE_CHECKING:  # the stages' result types, imported where they are made
    from ..stages.spectrum.spectrum import Spectrum
    from ..stages.surfaces.nodal import NodalCurves
    from ..stages.surfaces.zeroset import ZeroSurface
    from ..stages.topology.homology import Topology

Class = tuple[int, ...]


@dataclass
class CharacterSection:
    """Eigenfunction ``eigen`` of a character's Laplacian and its zero set: ``curves`` (a
    complex bundle) or ``surface`` (a real one). ``multiplicity`` > 1: the eigenvalue is
    degenerate and this is one vector of its eigenspace, whose nodal sets differ."""

    spectrum: Spectrum
    bundle: Bundle
    eigen: int
    vector: np.ndarray
    multiplicity: int = 1
    curves: NodalCurves | None = None
    surface: ZeroSurface | None = None

    @property
    def degenerate(self) -> bool:
        return self.multiplicity > 1

    def note(self) -> str | None:
        if not self.degenerate:
            return None
        lam = float(self.spectrum.eigenvalues[self.eigen])
        return (f"eigenvalue {lam:.6g} has multiplicity {self.multiplicity}: the zero set of a "
                "degenerate eigenspace is not determined (this is the zero set of one "
                "eigenvector of it)")


@dataclass
class PipelineResult:
    """Everything one run produced; :meth:`report` is the JSON-able summary."""

    mesh: TetMesh
    topology: Topology
    basis: ClassBasis
    holonomy: Class
    bundle: Bundle
    spectrum: Spectrum
    eigen: int
    surface: ZeroSurface | None = None
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def eigenvalues(self) -> np.ndarray:
        return self.spectrum.eigenvalues

    @property
    def class_name(self) -> str:
        return self.basis.name_of(self.holonomy)

    def report(self) -> dict:
        from .report import spectrum_report, surface_report, topology_summary

        rep = {"mesh": self.mesh.summary(),
               "topology": topology_summary(self.mesh, self.topology, self.basis),
               "holonomy": list(self.holonomy), "class": self.class_name,
               "flip": flipped_loops(self.basis, self.holonomy),
               **spectrum_report(self.spectrum, self.eigen),
               "timings": {k: round(v, 4) for k, v in self.timings.items()}}
        if self.surface is not None:
            rep["surface"] = surface_report(self.surface)
        return rep


def flipped_loops(basis: ClassBasis, h: Class) -> list[str]:
    """Names of the loops around which the class h has holonomy −1."""
    if basis.holonomy.shape[1] == 0:
        return []
    t = (np.asarray(h, dtype=np.int64) @ basis.holonomy.astype(np.int64)) % 2
    return [basis.loop_names[j] for j in np.flatnonzero(t)]
