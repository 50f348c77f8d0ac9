"""Find and import petsc4py/slepc4py (real arithmetic) and mpi4py without user set-up.

Debian's ``python3-petsc4py`` installs a ``.pth`` file that adds ``$PETSC_DIR/lib/python3/
dist-packages`` to ``sys.path`` at interpreter start, and the unversioned ``/usr/lib/petsc``
it falls back to exists only with the -dev packages. So before importing we set ``PETSC_DIR`` /
``SLEPC_DIR`` (unless the user did, e.g. a cluster module) to the newest real-arithmetic folder
under ``/usr/lib/petscdir`` / ``/usr/lib/slepcdir`` and put their ``dist-packages`` on
``sys.path`` ourselves. OpenMPI refuses to start as root unless told: we set
``OMPI_ALLOW_RUN_AS_ROOT(_CONFIRM)`` for root (containers, CI). Nothing here exits the process.
"""

from __future__ import annotations

import glob
import os
import sys
from types import ModuleType

from ..errors import Phrased

__all__ = ["PetscUnavailable", "configure_environment", "import_slepc"]

_ROOTS = {"PETSC_DIR": "/usr/lib/petscdir/petsc*/*-real",
          "SLEPC_DIR": "/usr/lib/slepcdir/slepc*/*-real"}


class PetscUnavailable(Phrased, RuntimeError):
    """petsc4py/slepc4py cannot be imported here (one-line message says how to get them)."""


def _newest(pattern: str) -> str | None:
    hits = sorted(glob.glob(pattern))
    return hits[-1] if hits else None


def configure_environment() -> dict[str, str]:
    """Set PETSC_DIR, SLEPC_DIR (when unset and Debian's folders exist), the OpenMPI root
    permission (when root) and extend sys.path; returns the variables it used."""
    used = {}
    for var, pattern in _ROOTS.items():
        path = os.environ.get(var) or _newest(pattern)
        if not path:
            continue
        os.environ[var] = path
        used[var] = path
        site = os.path.join(path, "lib", "python3", "dist-packages")
        if os.path.isdir(site) and site not in sys.path:
            sys.path.append(site)
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        os.environ.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
        os.environ.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    return used


def import_slepc() -> tuple[ModuleType, ModuleType]:
    """(PETSc, SLEPc) modules, initialised once; raises :class:`PetscUnavailable`."""
    configure_environment()
    try:
        import slepc4py

        if not getattr(slepc4py, "_flatbundle_init", False):
            slepc4py.init([sys.argv[0]])  # PETSc options come from us, not the command line
            slepc4py._flatbundle_init = True
        from petsc4py import PETSc
        from slepc4py import SLEPc
    except ImportError as exc:
        raise PetscUnavailable(
            f"$solver slepc needs petsc4py and slepc4py ({exc}): run `bash setup.sh --mpi` "
            "and use .venv-mpi/bin/flatbundle, or load a PETSc/SLEPc module and set PETSC_DIR, "
            "SLEPC_DIR", field="solver", value="slepc") from exc
    if PETSc.ScalarType().dtype.kind != "f":
        raise PetscUnavailable("$solver slepc needs a real-arithmetic PETSc build (complex "
                               "bundles use the real 2n form); set PETSC_DIR to a real build",
                               field="solver", value="slepc")
    return PETSc, SLEPc
