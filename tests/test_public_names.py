"""What one module of the core takes from another is public (issue 22): no ``from .x import
_name`` between the package's own modules (numpy's private switch in hugepages is not ours)."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_no_underscore_name_is_imported_across_the_packages_modules():
    found = []
    for path in sorted((ROOT / "core").rglob("*.py")) + sorted((ROOT / "flatbundle_addon")
                                                              .rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.level or "flatbundle" in
                                                     (node.module or "")):
                found += [f"{path.relative_to(ROOT)}:{node.lineno}: {a.name}"
                          for a in node.names
                          if a.name.startswith("_") and not a.name.startswith("__")]
    assert found == []


def _resolves(path: Path, ref: str) -> bool:
    """A relative Sphinx reference (``.loops.holonomy_along_polyline``, ``..mesh.errors``)
    names a module of the tree and, after it, a name that module defines."""
    dots = len(ref) - len(ref.lstrip("."))
    here = path.parent
    for _ in range(dots - 1):
        here = here.parent
    parts = [p for p in ref.lstrip(".").split(".") if p]
    module = path if not parts else None
    while parts and ((here / parts[0]).is_dir() or (here / f"{parts[0]}.py").exists()):
        if (here / parts[0]).is_dir():
            here = here / parts.pop(0)
            module = here / "__init__.py"
        else:
            module = here / f"{parts.pop(0)}.py"
            break
    if module is None and dots == 1 and parts[0][:1].isupper():  # .Class.member: by its name
        module = next((p for p in (ROOT / "core").rglob("*.py")
                       if f"class {parts[0]}" in p.read_text()), path)
        parts = parts[1:] or parts
    if module is None:
        module = path  # a name of this very module
    if not parts:
        return True
    text = module.read_text() if module.exists() else ""
    return any(f"{kw} {parts[0]}" in text for kw in ("def", "class")) or \
        f"\n{parts[0]} =" in text or f"\n{parts[0]}:" in text or f"import {parts[0]}" in \
        text or f", {parts[0]}" in text


def test_relative_references_in_docstrings_name_what_exists():
    import re

    stale = []
    for path in sorted((ROOT / "core").rglob("*.py")):
        for i, line in enumerate(path.read_text().splitlines(), 1):
            for ref in re.findall(r":(?:func|mod|class|meth|data|attr):`~?(\.[^`]+)`", line):
                if not _resolves(path, ref):
                    stale.append(f"{path.relative_to(ROOT)}:{i}: {ref}")
    assert stale == []


def test_the_pipelines_results_are_typed_as_what_they_are():
    """Pipeline.topology / spectrum / surface / cut (and PipelineResult's fields) are annotated
    with the stage's own result types, and return exactly those."""
    import typing

    from flatbundle.core.app import pipeline as pl
    from flatbundle.core.app import results
    from flatbundle.core.mesh.structured import torus3_mesh
    from flatbundle.core.stages.spectrum.spectrum import Spectrum
    from flatbundle.core.stages.surfaces.cuts import HarmonicCut
    from flatbundle.core.stages.surfaces.zeroset import ZeroSurface
    from flatbundle.core.stages.topology.homology import Topology

    ns = {"Topology": Topology, "Spectrum": Spectrum, "ZeroSurface": ZeroSurface,
          "HarmonicCut": HarmonicCut}
    P = pl.Pipeline
    hints = {name: typing.get_type_hints(fn, localns=ns)["return"] for name, fn in [
        ("topology", P.topology.func), ("spectrum", P.spectrum), ("surface", P.surface),
        ("cut", P.cut)]}
    assert hints == {"topology": Topology, "spectrum": Spectrum, "surface": ZeroSurface,
                     "cut": tuple[ZeroSurface, HarmonicCut]}
    fields = typing.get_type_hints(results.PipelineResult, localns=ns)
    assert fields["topology"] is Topology and fields["spectrum"] is Spectrum
    pipe = P(torus3_mesh(3))
    h = (1, 0, 0)
    assert type(pipe.topology) is Topology and type(pipe.spectrum(h, 1, 4)) is Spectrum
    assert type(pipe.surface(h, 1, 4)) is ZeroSurface
