"""Fresh large arrays without synchronous memory compaction.

numpy (≥ 1.20, on Linux) marks every new array of ≥ 4 MB with ``madvise(MADV_HUGEPAGE)``. Where
the kernel's transparent-hugepage ``defrag`` setting is ``madvise`` or ``defer+madvise`` (a
common default), a page fault in such an array first compacts memory to find a huge page, in
the faulting thread. The pipeline makes many short-lived arrays of tens to hundreds of MB, so
that became the largest single cost on such machines: measured on this project's 2-core
machine (defrag ``madvise``), a 196k-tet assembly took 2.66 s on its first call and 0.36 s on
its second (system time 2.85 s of a 4.8 s run), and the whole ``flatbundle surface`` process
on that mesh 5.56 → 4.50 s wall (``farm-bench`` pairs, ratio 0.85) without the advice.

:func:`avoid_compaction_stalls` turns numpy's advice off for this process in exactly those
settings, once, at the first large arrays (:func:`before_large_arrays`: a mesh is validated,
a Laplacian assembled), never at import; the numbers computed are the same (only where the
pages come from changes). An explicit ``NUMPY_MADVISE_HUGEPAGE`` in the environment is the
user's choice and is left alone.
"""

from __future__ import annotations

import functools
import os
import sys

__all__ = ["avoid_compaction_stalls", "before_large_arrays", "stalling_defrag"]

_DEFRAG = "/sys/kernel/mm/transparent_hugepage/defrag"


def stalling_defrag(path: str | None = None) -> bool:
    """True where madvised huge pages are compacted synchronously at fault time (the selected
    ``defrag`` mode, in brackets in the sysfs file, is ``madvise`` or ``defer+madvise``)."""
    try:
        with open(path or _DEFRAG) as fh:
            text = fh.read()
    except OSError:
        return False
    start, end = text.find("["), text.find("]")
    return 0 <= start < end and text[start + 1:end] in ("madvise", "defer+madvise")


def _setter():
    try:  # numpy 2
        from numpy._core.multiarray import _set_madvise_hugepage
    except ImportError:  # numpy 1.x (numpy.core is a deprecated alias in 2.x)
        from numpy.core.multiarray import _set_madvise_hugepage
    return _set_madvise_hugepage


def avoid_compaction_stalls() -> bool:
    """Turn off numpy's huge-page advice where it stalls page faults (see the module doc);
    returns whether it was turned off. Linux only; a no-op elsewhere, when the user set
    ``NUMPY_MADVISE_HUGEPAGE``, or when this numpy has no such switch."""
    if not sys.platform.startswith("linux") or "NUMPY_MADVISE_HUGEPAGE" in os.environ:
        return False
    if not stalling_defrag():
        return False
    try:
        _setter()(False)
    except (ImportError, AttributeError):
        return False
    return True


@functools.cache
def before_large_arrays() -> bool:
    """:func:`avoid_compaction_stalls`, once per process: called where the first large arrays
    are made (:meth:`.mesh.tetmesh.TetMesh.from_arrays`, :func:`.stages.spectrum.fem.assemble`)."""
    return avoid_compaction_stalls()
