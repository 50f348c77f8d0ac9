"""Stage 5, surfaces (paper §9–10): the zero set of a section (zeroset) and its topology
(surftopo), near-crossings decided (crossings), the orientation seam (seam), slivers merged
(slivers), mean curvature (curvature, sectioncurv), harmonic cuts (cuts) and nodal curves of
complex sections (nodal)."""
