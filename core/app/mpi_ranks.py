"""The CLI under ``mpirun`` (``--solver slepc``): ranks other than 0 run the same command —
its collective assembly and solves — silently and write nothing; rank 0 prints and writes.

A failure on some ranks only must not leave the others waiting in a collective forever (rank 0
alone checks and writes the output files; a rank can run out of memory). So every rank ends
the command in one agreement on a private duplicate of COMM_WORLD (:func:`on_ranks`): a
non-blocking all-gather of the exit codes. A rank that succeeded waits for it (the failed ones
either join it or abort the job); a failed rank waits at most ``AGREE_SECONDS``: when every rank
joins (they all failed the same way, or the others had finished), all exit with the largest code
and a failure on a worker alone is printed by that worker; otherwise the others are still inside
the computation, which can no longer finish, and the failed rank aborts the whole job
(``MPI_Abort``, after its one-line error) instead of hanging.
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback
from collections.abc import Callable, Mapping
from typing import Any

from ..errors import Phrased

#: how long a failed rank waits for the others to reach the end before aborting the job
AGREE_SECONDS = 5.0


def _world() -> Any:
    """COMM_WORLD when this process is one of several MPI ranks, else None."""
    try:
        from mpi4py import MPI
    except ImportError:
        return None
    comm = MPI.COMM_WORLD
    return comm if comm.Get_size() > 1 else None


def run_worker(args: argparse.Namespace, errors: tuple[type[BaseException], ...],
               names: Mapping[str, str] | None = None) -> tuple[int, str]:
    """A non-root MPI rank: the same command with no output files, plots or prints; ``(exit
    code, error line)``: (2, the error) on the ``errors`` the root reports, else (0, "")."""
    for name in ("out", "plot", "cocycle_out"):
        if getattr(args, name, None) and args.command != "run":
            setattr(args, name, None)
    if args.command == "run":
        args.no_write = True
    try:
        args.func(args)
    except errors as exc:
        return 2, error_line(exc, names)
    return 0, ""


def error_line(exc: BaseException, names: Mapping[str, str] | None = None) -> str:
    """The first line of an error's message (its settings named as ``names`` says: the CLI's
    flags, :mod:`...errors`), or its type's name when it has none."""
    text = exc.worded(names) if isinstance(exc, Phrased) else str(exc)
    return (text.splitlines() or [type(exc).__name__])[0]


def agree(comm: Any, code: int, seconds: float | None) -> list[int] | None:
    """Every rank's exit code (a non-blocking all-gather on ``comm``), or None when the other
    ranks have not all joined within ``seconds`` (None: wait for ever)."""
    import numpy as np
    from mpi4py import MPI

    send = np.array([code], dtype=np.int32)
    recv = np.zeros(comm.Get_size(), dtype=np.int32)
    req = comm.Iallgather([send, MPI.INT], [recv, MPI.INT])
    end = None if seconds is None else time.monotonic() + seconds
    while not req.Test():
        if end is not None and time.monotonic() > end:
            return None
        time.sleep(0.01)  # not a busy wait: the ranks share the cores
    return recv.tolist()


def on_ranks(args: argparse.Namespace, root: Callable[[], int],
             errors: tuple[type[BaseException], ...],
             names: Mapping[str, str] | None = None) -> int:
    """Run the command on this rank (``root()`` on rank 0: it prints its own error line;
    :func:`run_worker` elsewhere) and settle the exit code with the other ranks (module doc).
    Without MPI, or on a single rank, just ``root()``."""
    world = _world()
    if world is None:
        return root()
    comm = world.Dup()  # every rank gets here first, before any of the command's collectives
    rank = comm.Get_rank()
    msg = ""
    try:
        if rank == 0:
            code = root()
        else:
            code, msg = run_worker(args, errors, names)
    except KeyboardInterrupt:
        code = 130
    except BaseException as exc:  # noqa: BLE001 — a bug: still never leave the others waiting
        traceback.print_exc()
        code, msg = 1, f"{type(exc).__name__}: {exc}"
    codes = agree(comm, code, AGREE_SECONDS if code else None)
    if codes is None:  # the others are still computing and would wait for this rank for ever
        if rank and msg:
            print(f"flatbundle: error on MPI rank {rank}: {msg}", file=sys.stderr)
        print(f"flatbundle: MPI rank {rank} failed while the others were still computing: "
              "stopping all ranks", file=sys.stderr)
        sys.stderr.flush()
        world.Abort(code)
    if rank and code and codes[0] == 0:  # rank 0 succeeded and cannot know why this one failed
        print(f"flatbundle: error on MPI rank {rank}: {msg}", file=sys.stderr)
    comm.Free()
    return max(codes)
