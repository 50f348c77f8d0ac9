"""The README's main job (scripts/trefoil_seifert.py) runs headless in the bpy module and
writes a .blend and a picture of the elongated trefoil's Seifert surface (paper Fig. 4)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_readme_main_job_writes_blend_and_png(tmp_path):
    pytest.importorskip("bpy")
    proc = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "trefoil_seifert.py"), "--resolution",
         "coarse", "--size", "96", "--samples", "2", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["preset"] == "trefoil-elongated"
    assert (report["euler_characteristic"], report["boundary_loops"]) == (-1, 1)
    assert report["orientable"] and report["genus"] == 1
    png, blend = Path(report["png"]), Path(report["blend"])
    assert png.stat().st_size > 1000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert blend.stat().st_size > 10000
