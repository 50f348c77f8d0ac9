"""How a source is meshed: once at a :class:`..meshing.resolution.Resolution`, or by the adaptive
strategy (:mod:`.adaptive`) from one. The user spells the strategy ``adaptive`` where a resolution
goes (``--resolution``, the job's ``"resolution"``); :meth:`MeshPlan.parse` turns that spelling,
once at the edge, into the strategy and its base resolution. Light on purpose: the CLI imports it
to parse its arguments."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..meshing.resolution import UNSET, Resolution

#: the user's spelling of the adaptive strategy, where a resolution goes
ADAPTIVE = "adaptive"
#: the adaptive strategy's first round: this uniform level
ADAPTIVE_START = Resolution(level="coarse")


@dataclass(frozen=True)
class MeshPlan:
    """``strategy`` ``uniform`` (mesh once, at ``resolution``) or ``adaptive`` (from
    ``resolution``, remeshed near the zero surface round after round, :mod:`.adaptive`)."""

    resolution: Resolution = UNSET
    strategy: str = "uniform"

    @classmethod
    def parse(cls, value: Any) -> MeshPlan:
        """The edge's one parse: ``"adaptive"`` → the adaptive strategy from
        ``ADAPTIVE_START``; a MeshPlan as is; anything else through :meth:`Resolution.parse`."""
        if isinstance(value, MeshPlan):
            return value
        if isinstance(value, str) and value == ADAPTIVE:
            return cls(ADAPTIVE_START, ADAPTIVE)
        return cls(Resolution.parse(value))

    @property
    def adaptive(self) -> bool:
        """Whether the adaptive strategy meshes the source."""
        return self.strategy == ADAPTIVE
