"""Seconds per click of the Blender add-on: the persistent job server against a fresh one-shot
child per click (issue "let the add-on keep its solved pipeline alive between clicks").

    PYTHONPATH=<parent of the flatbundle package> .venv/bin/python benchmarks/bench_session.py
        [--trefoil-edge 0.0165] [--hopf-edge 0.0126] [--k 10]

Two ~200k-tet link complements (gmsh, cached in the mesh cache after the first run; the edge
factors give 199,789 and 196,732 tets): the trefoil (first compute, then the same class with a
new eigen index) and the Hopf link (first compute, then two new classes). Each click is timed
in the parent from sending the job to reading its result (``wall``) — through one
:class:`JobServer` for the whole session, and through a new :class:`JobRunner` child per click —
with the child's own job seconds beside it. Targets: new eigen index ≤ 1 s, new class ≤ 3 s.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _runner_module():
    """The add-on's flatbundle_addon/runner.py (bpy-free: importing the add-on package
    imports no bpy)."""
    from flatbundle.flatbundle_addon import runner

    return runner


def _resolution(edge: float) -> dict:
    return {"edge_length_fac": edge, "optimize": True, "num_opt_iter": 20, "stop_energy": 10.0}


def _click(job, submit) -> tuple[float, dict]:
    t0 = time.perf_counter()
    submit()
    while not job.poll():
        time.sleep(0.005)
    wall = time.perf_counter() - t0
    if job.error:
        raise SystemExit(f"job failed: {job.error}")
    return wall, job.result()[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trefoil-edge", type=float, default=0.0165)
    ap.add_argument("--hopf-edge", type=float, default=0.0126)
    ap.add_argument("--k", type=int, default=10)
    args = ap.parse_args()

    from flatbundle.core.app.presets import build_preset_domain
    from flatbundle.core.meshing.resolution import Resolution

    sources = {"trefoil": _resolution(args.trefoil_edge), "hopf-link": _resolution(args.hopf_edge)}
    for name, res in sources.items():  # mesh once (or load the cached mesh) before timing
        t0 = time.perf_counter()
        mesh = build_preset_domain(name, resolution=Resolution.parse(res)).mesh
        print(f"{name}: {mesh.n_tets} tets, {mesh.n_vertices} vertices "
              f"(mesh ready in {time.perf_counter() - t0:.1f} s)")

    def spec(name: str, **kw) -> dict:
        return {"action": "compute", "source": {"kind": "preset", "name": name},
                "resolution": sources[name], "k": args.k, **kw}

    clicks = [("trefoil", "first compute (eigen 0)", spec("trefoil", eigen=0)),
              ("trefoil", "same class, eigen 1", spec("trefoil", eigen=1)),
              ("trefoil", "same class, eigen 5", spec("trefoil", eigen=5)),
              ("hopf-link", "first compute (flip A)", spec("hopf-link", holonomy=[1, 0])),
              ("hopf-link", "new class (flip B)", spec("hopf-link", holonomy=[0, 1])),
              ("hopf-link", "new class (flip A, B)", spec("hopf-link", holonomy=[1, 1]))]

    runner = _runner_module()
    server = runner.JobServer().start()
    progress = server.workdir / "progress.jsonl"
    while b'"ready"' not in progress.read_bytes():  # the child has imported the core
        time.sleep(0.01)
    rows = []
    try:
        for name, what, sp in clicks:
            wall, summary = _click(server, lambda sp=sp: server.submit(sp))
            rows.append({"source": name, "click": what, "server": wall,
                         "server_job": summary["seconds"], "reused": summary["reused"],
                         "stages": summary["timings"], "tets": summary["mesh"]["tets"]})
    finally:
        server.stop()
    for row, (_, _, sp) in zip(rows, clicks, strict=True):
        job = runner.JobRunner(sp)
        try:
            wall, summary = _click(job, job.start)
        finally:
            job.cleanup()
        row["oneshot"], row["oneshot_job"] = wall, summary["seconds"]

    print(f"\n{os.cpu_count()} CPUs, k = {args.k}; seconds per click (wall: submit to result "
          "read; job: inside the child)")
    head = (f"{'source':10} {'click':24} {'tets':>7} {'server':>7} {'(job)':>7} "
            f"{'one-shot':>8} {'(job)':>7}  server stages")
    print(head + "\n" + "-" * len(head))
    for r in rows:
        stages = ", ".join(f"{k} {v:.2f}" for k, v in r["stages"].items())
        print(f"{r['source']:10} {r['click']:24} {r['tets']:>7} {r['server']:7.2f} "
              f"{r['server_job']:7.2f} {r['oneshot']:8.2f} {r['oneshot_job']:7.2f}  {stages}")


if __name__ == "__main__":
    main()
