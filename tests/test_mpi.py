"""``--solver slepc`` under ``mpirun -n 1`` and ``-n 2`` gives the serial CHOLMOD spectrum.

Each test runs ``mpirun -n N .venv-mpi/bin/python -m flatbundle.core spectrum|surface ... --solver
slepc --json`` (the venv of ``bash setup.sh --mpi``) on a committed fixture and compares with
the serial pipeline solved here, in this environment (CHOLMOD): eigenvalues to 1e-8 relative
(absolute 1e-10·λ_max for the constant section's λ = 0), the same number of pairs (repeated
eigenvalues complete: the 3-torus has 6-fold ones), and the zero surface's topology.
Skipped, with one line, where .venv-mpi or mpirun is absent.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
MPI_PYTHON = ROOT / ".venv-mpi" / "bin" / "python"
MPIRUN = shutil.which("mpirun")
FIX = Path(__file__).parent / "fixtures"

pytestmark = pytest.mark.skipif(
    not (MPI_PYTHON.exists() and MPIRUN),
    reason="no MPI environment (.venv-mpi and mpirun): run `bash setup.sh --mpi` to test "
           "--solver slepc")


def mpi_json(n: int, *args: str) -> dict:
    """Run the CLI on n ranks; exactly one JSON line (rank 0's) must come out."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OMPI_ALLOW_RUN_AS_ROOT": "1",
           "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1", "OMPI_MCA_rmaps_base_oversubscribe": "1",
           "OMPI_MCA_mpi_yield_when_idle": "1"}  # waiting ranks yield (CI shares its cores)
    cmd = [MPIRUN, "-n", str(n), str(MPI_PYTHON), "-m", "flatbundle.core", *args, "--json"]
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300, cwd=ROOT)
    assert res.returncode == 0, res.stderr[-2000:]
    lines = [line for line in res.stdout.splitlines() if line.strip()]
    assert len(lines) == 1, f"expected rank 0's JSON only, got {len(lines)} lines"
    return json.loads(lines[0])


def serial(mesh: str, order: int, k: int, holonomy=None, phases=None):
    from flatbundle.core.app.source_spec import open_source

    pipe = open_source(mesh).pipeline(solver="auto")
    if phases is not None:
        return pipe, pipe.character_spectrum(phases, None, order, k)
    return pipe, pipe.spectrum(tuple(holonomy), order, k)


def assert_same(ref: np.ndarray, got: list[float]) -> None:
    got = np.asarray(got)
    assert got.shape == ref.shape, (got, ref)
    np.testing.assert_allclose(got, ref, rtol=1e-8, atol=1e-10 * abs(ref[-1]))


@pytest.mark.parametrize("ranks, mesh, order, hol, k", [
    (1, "trefoil.npz", 1, [0], 6),  # trefoil complement, trivial: λ0 = 0 (Neumann constant)
    (1, "unknot.npz", 2, [1], 6),  # box minus a solid torus, P2 twisted
    (2, "torus3", 1, [0, 0, 0], 8),  # closed 3-torus: 0 and a 6-fold eigenvalue, complete
    (1, "torus3", 2, [1, 1, 0], 6),  # 3-torus, twisted around two loops, P2 (2-fold pairs)
])
def test_slepc_matches_serial(ranks, mesh, order, hol, k):
    path = str(FIX / mesh) if mesh.endswith(".npz") else mesh
    _, ref = serial(path, order, k, holonomy=hol)
    out = mpi_json(ranks, "spectrum", path, "--solver", "slepc", "--order", str(order),
                   "--k", str(k), "--holonomy", ",".join(map(str, hol)))
    assert out["solver"] == f"slepc-mumps ({ranks} ranks)"
    assert out["dofs"] == ref.dofs
    assert_same(ref.eigenvalues, out["eigenvalues"])


def test_slepc_complex_character_real_form():
    """A U(1) character (phase 0.3, ψ complex) through the real 2n form: each eigenvalue once."""
    path = str(FIX / "unknot.npz")
    _, ref = serial(path, 1, 4, phases=[0.3])
    out = mpi_json(2, "spectrum", path, "--solver", "slepc", "--k", "4", "--phases", "0.3")
    assert_same(ref.eigenvalues, out["eigenvalues"])


def test_slepc_iterative_matches_serial():
    path = str(FIX / "trefoil.npz")
    _, ref = serial(path, 1, 6, holonomy=[1])
    out = mpi_json(1, "spectrum", path, "--solver", "slepc-iterative", "--k", "6")
    assert out["solver"] == "slepc-lobpcg-gamg (1 ranks)"
    assert_same(ref.eigenvalues, out["eigenvalues"])


def test_slepc_zero_surface_topology(tmp_path):
    """Trefoil complement, twisted, 2 ranks: the serial eigenvalues, and the zero surface of
    the ground state with the same χ, boundary loops, orientability and crosscaps; rank 0
    alone writes the file."""
    path = str(FIX / "trefoil.npz")
    pipe, ref = serial(path, 1, 8, holonomy=[1])
    want = pipe.surface((1,), 1, 8, 0).topology()
    ply = tmp_path / "zero.ply"
    out = mpi_json(2, "surface", path, "--solver", "slepc", "--k", "8", "--out", str(ply))
    assert out["solver"] == "slepc-mumps (2 ranks)"
    assert_same(ref.eigenvalues, out["eigenvalues"])
    for key in ("euler_characteristic", "boundary_loops", "components", "orientable",
                "crosscaps", "triangles"):
        assert out[key] == want[key], key
    assert ply.exists() and ply.read_bytes().startswith(b"ply")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["zero.ply"]  # no stray temp files


def mpi_run(n: int, *args: str, timeout: float = 90) -> subprocess.CompletedProcess:
    """Run ``args`` (after the python) on n ranks; a hang fails the test at ``timeout``."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OMPI_ALLOW_RUN_AS_ROOT": "1",
           "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1", "OMPI_MCA_rmaps_base_oversubscribe": "1",
           "OMPI_MCA_mpi_yield_when_idle": "1"}
    return subprocess.run([MPIRUN, "-n", str(n), str(MPI_PYTHON), *args], capture_output=True,
                          text=True, env=env, timeout=timeout, cwd=ROOT)


def test_an_error_on_rank_0_alone_stops_every_rank():
    """Rank 0 alone checks the output paths: a bad --plot fails there while rank 1 goes on
    into the collective assembly. The job must end (it used to wait for ever) with rank 0's
    one-line error and a non-zero code."""
    t0 = time.monotonic()
    res = mpi_run(2, "-m", "flatbundle.core", "spectrum", str(FIX / "trefoil.npz"), "--solver",
                  "slepc", "--k", "4", "--plot", "spectrum.txt")
    assert res.returncode != 0 and time.monotonic() - t0 < 60
    assert "flatbundle: error: --plot must end in .png, not '.txt'" in res.stderr
    assert "stopping all ranks" in res.stderr and res.stdout.strip() == ""


WORKER_FAILS = """
import argparse, sys
from mpi4py import MPI
from flatbundle.core.app import mpi_ranks
mpi_ranks.AGREE_SECONDS = 2.0
def fail(args):
    raise OSError("no space left on this rank")
def root():
    if sys.argv[1] == "collective":
        MPI.COMM_WORLD.barrier()  # a collective the failed rank never joins
    print("root done", flush=True)
    return 0
args = argparse.Namespace(command="spectrum", func=fail)
sys.exit(mpi_ranks.on_ranks(args, root, (OSError,)))
"""


@pytest.mark.parametrize("where", ["collective", "finished"])
def test_an_error_on_a_worker_alone_is_said_and_never_hangs(tmp_path, where):
    """Rank 1 fails: while rank 0 waits in a collective the job is aborted with rank 1's error;
    when rank 0 had finished, both exit with code 2 and rank 1 says why (rank 0 cannot)."""
    script = tmp_path / "worker_fails.py"
    script.write_text(WORKER_FAILS)
    res = mpi_run(2, str(script), where, timeout=60)
    assert "flatbundle: error on MPI rank 1: no space left on this rank" in res.stderr
    if where == "collective":
        assert res.returncode != 0 and "stopping all ranks" in res.stderr
        assert "root done" not in res.stdout
    else:
        assert res.returncode == 2 and "root done" in res.stdout
        assert "stopping all ranks" not in res.stderr
