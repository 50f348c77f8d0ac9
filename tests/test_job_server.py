"""The persistent job server (``python -m flatbundle.core.app.child --serve WORKDIR``): the
Blender add-on's child process kept alive between clicks. No bpy here: the server is driven
through its stdin/stdout protocol (core/app/server.py) in a real child process, and its request
loop and source cache in-process."""

from __future__ import annotations

import io
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import flatbundle
from flatbundle.core.app.job import run_job
from flatbundle.core.app.server import SourceCache, serve
from flatbundle.core.app.source_spec import SourceSpec

FIXTURES = Path(__file__).parent / "fixtures"


def source_key(spec: dict) -> tuple:
    return SourceSpec.from_json(spec).key()

UNKNOT = {"source": {"kind": "preset", "name": "unknot"}, "resolution": "coarse", "k": 4}
#: keys that depend on the process and its cache, not on the result
VOLATILE = ("seconds", "reused", "timings")


class Server:
    """A server child with stdout in a file, as the add-on's runner starts it."""

    def __init__(self, tmp: Path) -> None:
        self.workdir = tmp / "server"
        self.out_path = tmp / "stdout.jsonl"
        env = dict(os.environ)
        root = str(Path(flatbundle.__file__).parent.parent)  # this checkout's package parent
        env["PYTHONPATH"] = os.pathsep.join([root, *filter(None, [env.get("PYTHONPATH")])])
        with open(self.out_path, "wb") as out, open(tmp / "stderr.txt", "wb") as err:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "flatbundle.core.app.child", "--serve", str(self.workdir)],
                stdin=subprocess.PIPE, stdout=out, stderr=err, env=env)
        self.ready = self.wait_for(lambda m: m.get("ready"), 60)

    def messages(self) -> list[dict]:
        return [json.loads(line) for line in self.out_path.read_text().splitlines() if line]

    def wait_for(self, pred, timeout: float = 120) -> dict:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for msg in self.messages():
                if pred(msg):
                    return msg
            assert self.proc.poll() is None, "the server ended"
            time.sleep(0.02)
        raise AssertionError("no answer from the server")

    def send(self, obj: dict | str) -> None:
        line = obj if isinstance(obj, str) else json.dumps(obj)
        self.proc.stdin.write((line + "\n").encode())
        self.proc.stdin.flush()

    def request(self, rid: str, spec: dict) -> tuple[dict, dict | None, dict]:
        """(final message, summary or None, arrays) of one request."""
        self.send({"id": rid, "spec": spec})
        end = self.wait_for(lambda m: m.get("id") == rid and ("done" in m or "error" in m))
        if "error" in end:
            return end, None, {}
        summary = json.loads((self.workdir / rid / "result.json").read_text())
        with np.load(self.workdir / rid / "result.npz") as data:
            arrays = {k: data[k] for k in data.files}
        return end, summary, arrays

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)
        if self.proc.stdin and not self.proc.stdin.closed:
            try:
                self.proc.stdin.close()
            except OSError:
                pass


@pytest.fixture
def server(tmp_path):
    srv = Server(tmp_path)
    yield srv
    srv.close()


def assert_same_result(a: dict, b: dict, arrays_a: dict, arrays_b: dict) -> None:
    a = {k: v for k, v in a.items() if k not in VOLATILE}
    b = {k: v for k, v in b.items() if k not in VOLATILE}
    assert np.allclose(a.pop("eigenvalues", []), b.pop("eigenvalues", []), rtol=1e-8, atol=1e-12)
    assert a == b
    assert set(arrays_a) == set(arrays_b)
    for key, arr in arrays_a.items():
        assert arr.shape == arrays_b[key].shape, key
        assert np.allclose(arr, arrays_b[key], atol=1e-6), key


def test_server_reuses_the_pipeline_and_matches_one_shot_jobs(server):
    """Analyze, compute eigen 0, compute eigen 1 on one child: the same summaries and arrays
    as one-shot jobs; the computes reuse the pipeline, and the new eigen index runs neither
    topology nor assembly nor a solve (the factorization and eigenpairs are kept)."""
    specs = {"a": {**UNKNOT, "action": "analyze"},
             "c0": {**UNKNOT, "action": "compute", "eigen": 0},
             "c1": {**UNKNOT, "action": "compute", "eigen": 1}}
    got = {}
    for rid, spec in specs.items():
        end, summary, arrays = server.request(rid, spec)
        assert end == {"id": rid, "done": True}
        ref, ref_arrays = run_job(spec)
        assert ref["reused"] is False
        assert_same_result(summary, ref, arrays, ref_arrays)
        got[rid] = summary
    assert got["a"]["reused"] is False and {"topology", "naming"} <= set(got["a"]["timings"])
    assert got["c0"]["reused"] is True and "topology" not in got["c0"]["timings"]
    assert "assembly" in got["c0"]["timings"]
    assert got["c1"]["reused"] is True
    # nothing but the new surface: no timing comparison (a loaded machine makes those flaky;
    # the work not done is the measure)
    assert not ({"topology", "naming", "bundle", "assembly", "factorization"}
                & set(got["c1"]["timings"]))
    assert "factorization" in ref["timings"]  # the one-shot job of the same spec factors
    stages = [m["stage"] for m in server.messages() if m.get("id") == "c1" and "stage" in m]
    assert "meshing" not in stages and stages[-1] == "done"


def test_new_class_on_a_link_reuses_topology(server):
    """Hopf link: a second class reuses mesh, topology and basis, and assembles its own
    bundle Laplacian."""
    spec = {"source": {"kind": "preset", "name": "hopf-link"}, "resolution": "coarse", "k": 3}
    _, first, _ = server.request("h1", {**spec, "holonomy": [1, 0]})
    _, second, arrays = server.request("h2", {**spec, "holonomy": [0, 1]})
    assert first["holonomy"] == [1, 0] and second["holonomy"] == [0, 1]
    assert second["reused"] is True and "topology" not in second["timings"]
    assert "assembly" in second["timings"]
    ref, ref_arrays = run_job({**spec, "holonomy": [0, 1]})
    assert_same_result(second, ref, arrays, ref_arrays)


def test_closing_stdin_ends_the_server_and_leaves_no_process(server):
    assert server.request("a", {**UNKNOT, "action": "analyze"})[0]["done"]
    pid = server.proc.pid
    assert server.ready["pid"] == pid
    t0 = time.monotonic()
    server.proc.stdin.close()
    assert server.proc.wait(5) == 0
    assert time.monotonic() - t0 < 5
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def test_quit_ends_the_server(server):
    server.send({"quit": True})
    assert server.proc.wait(5) == 0


def test_bad_requests_get_an_error_line_and_the_server_keeps_serving(server, tmp_path):
    server.send("not json")
    server.send({"id": "../escape", "spec": UNKNOT})
    server.send({"id": "nospec"})
    for rid, spec in [("missing", {"source": {"kind": "mesh", "path": str(tmp_path / "no.npz")}}),
                      ("preset", {"source": {"kind": "preset", "name": "no-such-preset"}}),
                      ("action", {**UNKNOT, "action": "explode"}),
                      ("class", {**UNKNOT, "holonomy": [1, 0, 1]}),
                      ("nopath", {"source": {"kind": "mesh"}})]:
        end, summary, _ = server.request(rid, spec)
        assert summary is None and end["error"] and "\n" not in end["error"], end
        assert end["error"][0].isupper() and end["error"].endswith("."), end  # a sentence
        assert not (server.workdir / rid / "result.json").exists()
    errors = [m for m in server.messages() if "error" in m]
    assert errors[0] == {"id": None, "error": "The request is not a JSON object."}
    assert errors[1]["id"] == "../escape" and errors[2]["id"] == "nospec"
    assert not (server.workdir.parent / "escape").exists()
    end, summary, _ = server.request("ok", {**UNKNOT, "action": "analyze"})
    assert end["done"] and summary["topology"]["h1"]["rank"] == 1
    assert server.proc.poll() is None


@pytest.mark.skipif(os.name != "posix", reason="re-parenting is POSIX behaviour")
def test_server_exits_when_its_parent_dies(tmp_path):
    """The parent dies while the server's stdin stays open elsewhere (here: held by the test):
    the parent-watch thread notices the new parent and ends the server."""
    root = str(Path(flatbundle.__file__).parent.parent)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [root, *filter(None, [os.environ.get("PYTHONPATH")])])}
    parent = subprocess.Popen(
        [sys.executable, "-c",
         "import subprocess, sys, time\n"
         "p = subprocess.Popen([sys.executable, '-m', 'flatbundle.core.app.child', '--serve', "
         f"{str(tmp_path / 'w')!r}], stdout=sys.stdout)\n"  # stdin: inherited from the test
         "time.sleep(120)\n"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
    try:
        pid = json.loads(parent.stdout.readline())["pid"]  # the server's ready line
        parent.kill()
        parent.wait(5)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and _alive(pid):
            time.sleep(0.05)
        assert not _alive(pid)
    finally:
        parent.stdin.close()
        parent.stdout.close()


def _alive(pid: int) -> bool:
    """The process exists and is not a zombie waiting for a (non-reaping) init."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True
    return state not in ("Z", "X")


# ---------------------------------------------------------------- in-process: loop and cache


def test_source_cache_keeps_two_sources_and_notices_a_changed_file(tmp_path):
    meshes = {}
    for name in ("unknot", "hopf-link", "solid-torus"):
        meshes[name] = tmp_path / f"{name}.npz"
        shutil.copy(FIXTURES / f"{name}.npz", meshes[name])

    def spec(name):
        return {"source": {"kind": "mesh", "path": str(meshes[name])}}

    cache = SourceCache()
    nothing = (lambda s, f: None), (lambda: False)
    assert cache.open(spec("unknot"), *nothing)[2] is False
    assert cache.open(spec("hopf-link"), *nothing)[2] is False
    assert cache.open(spec("unknot"), *nothing)[2] is True
    assert cache.open(spec("solid-torus"), *nothing)[2] is False  # drops hopf-link (LRU)
    assert len(cache) == 2
    assert cache.open(spec("unknot"), *nothing)[2] is True
    assert cache.open(spec("hopf-link"), *nothing)[2] is False
    st = meshes["hopf-link"].stat()
    os.utime(meshes["hopf-link"], ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert cache.open(spec("hopf-link"), *nothing)[2] is False  # the file changed
    # the same surface written twice (an .npz records its write time) is one source
    v, f = np.random.default_rng(0).random((4, 3)), np.array([[0, 1, 2], [0, 2, 3]])
    keys = []
    for i in range(2):
        np.savez(tmp_path / f"s{i}.npz", vertices=v, triangles=f)
        keys.append(source_key({"source": {"kind": "surface", "path": str(tmp_path / f"s{i}.npz")},
                                "resolution": "coarse"}))
    assert keys[0] == keys[1]
    assert source_key({**UNKNOT, "resolution": "preview"}) != source_key(UNKNOT)
    # a curve object's polylines: same points, radius and names are one source
    ckeys = []
    for i, r in enumerate((0.4, 0.4, 0.3)):
        np.savez(tmp_path / f"c{i}.npz", points=v, counts=np.array([4]))
        ckeys.append(source_key({"source": {"kind": "curves", "path": str(tmp_path / f"c{i}.npz"),
                                            "name": "K", "names": ["K"], "tube_radius": r}}))
    assert ckeys[0] == ckeys[1] != ckeys[2]


def test_serve_loop_in_process(tmp_path):
    mesh = str(FIXTURES / "unknot.npz")
    lines = [json.dumps({"id": "a", "spec": {"action": "analyze",
                                             "source": {"kind": "mesh", "path": mesh}}}),
             "", "[1, 2]",
             json.dumps({"id": "b", "spec": {"source": {"kind": "mesh", "path": mesh}, "k": 3}}),
             json.dumps({"quit": True}),
             json.dumps({"id": "never", "spec": {}})]
    out = io.StringIO()
    assert serve(tmp_path, io.StringIO("\n".join(lines) + "\n"), out, parent_watch=False) == 0
    msgs = [json.loads(line) for line in out.getvalue().splitlines()]
    assert msgs[0]["ready"] and {"id": "a", "done": True} in msgs
    assert {"id": None, "error": "The request is not a JSON object."} in msgs
    assert msgs[-1] == {"id": "b", "done": True} and not any(m.get("id") == "never" for m in msgs)
    summary = json.loads((tmp_path / "b" / "result.json").read_text())
    assert summary["reused"] is True and len(summary["eigenvalues"]) >= 3


def test_phase_slider_requests_reuse_the_pipeline(tmp_path):
    """What the add-on's phase slider sends: compute specs with ``phases``. After the first,
    each new phase reuses mesh and topology (no "topology" stage) and assembles its own
    bundle; nodal curves come back as curve arrays, phase ½ as the zero surface; the pipeline
    keeps at most a few characters."""
    from flatbundle.core.app.pipeline import MAX_CHARACTERS

    trefoil = {"source": {"kind": "preset", "name": "trefoil"}, "resolution": "coarse", "k": 4,
               "action": "compute"}
    cache = SourceCache()
    got = {}
    for th in (0.45, 0.4, 0.5, 0.3, 0.35, 0.42):
        got[th] = run_job({**trefoil, "phases": [th]}, sources=cache)
    first, arrays = got[0.45]
    assert first["reused"] is False and first["section"] == "complex"
    assert first["phase_generators"] == ["K"] and first["nodal"]["nodal_arcs"] == 3
    off = arrays["curve_offsets"]
    assert len(off) == 4 and off[-1] == len(arrays["curve_indices"])
    assert arrays["curve_indices"].max() < len(arrays["curve_vertices"])
    again, _ = got[0.4]
    assert again["reused"] is True and "topology" not in again["timings"]
    assert {"bundle", "assembly", "nodal"} <= set(again["timings"])
    half, half_arrays = got[0.5]
    assert half["section"] == "real" and len(half_arrays["surface_triangles"])
    assert "curve_vertices" not in half_arrays
    ((_, pipe),) = cache._entries.values()
    assert sum(key[0] == "character" for key in pipe._bundles) <= MAX_CHARACTERS


def test_watchdog_kills_the_child_of_a_dead_parent_and_removes_only_a_runner_folder(tmp_path):
    """core/app/watchdog.py in-process: a child that ends on its own leaves the watchdog with
    0 and its folder intact; a dead parent gets the child killed (1) and its folder removed if
    the runner made it (``flatbundle-job-*``), never a folder someone else named."""
    from flatbundle.core.app.watchdog import pid_alive, watch

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    for name, removed in (("flatbundle-job-1-x", True), ("my-results", False)):
        work = tmp_path / name
        (work / "tmp").mkdir(parents=True)
        (work / "tmp" / "partial.npz").write_bytes(b"x")
        quick = subprocess.Popen([sys.executable, "-c", "pass"])
        quick.wait()
        assert watch(os.getpid(), quick.pid, work, interval=0.01) == 0 and work.exists()
        child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
        try:
            t0 = time.monotonic()
            assert watch(dead.pid, child.pid, work, interval=0.01) == 1
            assert child.wait(5) != 0 and time.monotonic() - t0 < 5
            assert work.exists() is not removed
        finally:
            child.kill()
            child.wait()
    assert not pid_alive(dead.pid) and pid_alive(os.getpid())


def test_the_runner_receives_the_eigensolvers_fractions(tmp_path):
    """The add-on's JobServer on a moderate mesh (trefoil fixture, 2054 vertices): every
    progress line the child wrote is read by the runner's polls (recorded as applied, so no
    timing matters), and during "spectrum" at least one is a real fraction in (0, 1); within a
    stage the fractions increase, and the stages come in order."""
    from flatbundle.flatbundle_addon.runner import STAGES, JobServer

    job = JobServer()
    applied: list[dict] = []
    apply = job._apply
    job._apply = lambda msg: (applied.append(msg), apply(msg))
    try:
        job.submit({"action": "compute", "k": 6,
                    "source": {"kind": "mesh", "path": str(FIXTURES / "trefoil.npz")}})
        assert job.wait(120) and job.error is None, job.error
        written = [json.loads(line) for line in
                   (job.workdir / "progress.jsonl").read_text().splitlines() if line]
    finally:
        job.stop()
    mine = [m for m in written if m.get("id") == job.current and "stage" in m]
    assert [m for m in applied if "stage" in m] == mine  # every line reached the runner
    fractions = [m["fraction"] for m in mine if m["stage"] == "spectrum"]
    assert any(0.0 < f < 1.0 for f in fractions), mine
    assert fractions == sorted(fractions) and fractions[0] == 0.0
    order = [s for s in dict.fromkeys(m["stage"] for m in mine)]
    assert order == [s for s in STAGES if s in order]


def test_a_bad_tet_mesh_file_is_one_sentence_without_tet_numbers(tmp_path):
    """What the add-on reports for a mesh file with flat tets (run_job's JobError): the file,
    how many, where and what to do, but no tet numbers (those are for the CLI's --verbose)."""
    from flatbundle.core.app.job import JobError

    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [2, 2, 0]], float)
    np.savez(tmp_path / "flat.npz", points=pts, tets=np.array([[0, 1, 2, 3]] + [[0, 1, 4, 5]] * 3))
    with pytest.raises(JobError) as err:
        run_job({"action": "analyze", "source": {"kind": "mesh",
                                                 "path": str(tmp_path / "flat.npz")}})
    msg = str(err.value)
    assert msg.startswith("Mesh file flat.npz: 3 tetrahedra have zero volume"), msg
    assert "remesh" in msg and "tets" not in msg and "verbose" not in msg and msg.endswith(".")


_GIL_CHILD = """
import os, re, sys
from pathlib import Path
from flatbundle.core.app.server import watch_parent
work = Path(sys.argv[1])
(work / "tmp").mkdir(parents=True)
watch_parent(workdir=work)
print(os.getpid(), flush=True)
re.fullmatch(r"(a|aa)+b", "a" * 40)  # one C call of about a minute holding the GIL, as fTetWild
"""


@pytest.mark.skipif(os.name != "posix", reason="SIGKILL of the parent")
def test_a_child_holding_the_gil_stops_when_its_parent_dies_without_pdeathsig(tmp_path):
    """As on macOS and Windows (no PR_SET_PDEATHSIG): the parent is SIGKILLed while the child
    is inside one long C call that holds the GIL, so no thread of the child can run; the
    watchdog process kills the child and removes its folder within seconds."""
    root = str(Path(flatbundle.__file__).parent.parent)
    env = {**os.environ, "FLATBUNDLE_NO_PDEATHSIG": "1", "PYTHONPATH": os.pathsep.join(
        [root, *filter(None, [os.environ.get("PYTHONPATH")])])}
    work = tmp_path / "flatbundle-job-0-test"
    parent = subprocess.Popen(
        [sys.executable, "-c",
         "import subprocess, sys, time\n"
         f"subprocess.Popen([sys.executable, '-c', {_GIL_CHILD!r}, {str(work)!r}])\n"
         "time.sleep(120)\n"],
        stdout=subprocess.PIPE, env=env)
    pid = None
    try:
        pid = int(parent.stdout.readline())
        time.sleep(0.5)  # inside the C call now
        assert _alive(pid) and work.exists()
        parent.kill()
        parent.wait(5)
        t0 = time.monotonic()
        while (_alive(pid) or work.exists()) and time.monotonic() - t0 < 30:
            time.sleep(0.05)
        assert not _alive(pid), "the child went on"
        assert not work.exists(), "the child's folder stayed"
        assert time.monotonic() - t0 < 3.0
    finally:
        parent.kill()
        parent.stdout.close()
        if pid and pid > 0 and _alive(pid):
            os.kill(pid, 9)
