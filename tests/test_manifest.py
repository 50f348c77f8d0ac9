"""blender_manifest.toml, checked with Blender's own validator from the bpy module, and the
built linux-x64 extension installed with Blender's extension installer into a scratch user
folder, where its operator and its child-process job runner run."""

from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
MANIFEST = REPO / "blender_manifest.toml"


def _blender_ext() -> Path:
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        pytest.skip("the bpy module is not installed")
    root = Path(next(iter(spec.submodule_search_locations)))
    hits = sorted(root.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not hits:
        pytest.skip("blender_ext.py not found in the bpy module")
    return hits[-1]


def _load_blender_ext():
    spec = importlib.util.spec_from_file_location("_blender_ext", _blender_ext())
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_manifest_validates_with_blender_cli():
    out = subprocess.run([sys.executable, str(_blender_ext()), "validate", str(REPO)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "Success" in out.stdout


def test_manifest_validates_with_blender_python_api():
    ext = _load_blender_ext()
    result = ext.pkg_manifest_from_toml_and_validate_all_errors(str(MANIFEST), strict=True)
    assert not isinstance(result, list), result
    assert result.id == "flatbundle" and result.type == "add-on"
    assert result.blender_version_min == "4.2.13"
    assert result.license == ["SPDX:GPL-3.0-or-later"]


def test_manifest_contents():
    m = tomllib.loads(MANIFEST.read_text())
    assert m["schema_version"] == "1.0.0"
    # it writes temporary job files and keeps a mesh cache: the permission says so, and where
    assert "mesh cache" in m["permissions"]["files"]
    assert "~/.cache/flatbundle" in m["permissions"]["files"]
    assert m["wheels"] == []  # filled only in the staged build (scripts/build_extension.py)
    excl = m["build"]["paths_exclude_pattern"]
    for pattern in ("/tests/", "/benchmarks/", "/.venv/", "/envs/", "/.git/", "__pycache__/", ".*"):
        assert pattern in excl, pattern
    assert not any("wheels" in p for p in excl)  # listed wheels must stay in the zip


INSTALL_SCRIPT = r"""
import importlib.util, json, sys, tempfile
import bpy
zip_path = sys.argv[-1]
bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default",
                                         enable_on_install=True)
ops_mod = sys.modules[bpy.types.FLATBUNDLE_OT_compute.__module__]
bpy.ops.wm.read_homefile(use_empty=True)
s = bpy.context.scene.flatbundle
s.source, s.preset = "PRESET", "trefoil"
s.use_preset_resolution, s.resolution, s.k = False, "coarse", 4
res = bpy.ops.flatbundle.compute()  # execute(): in this process, as in background mode
surface = {key: getattr(s, key) for key in
           ("euler_characteristic", "boundary_loops", "components", "orientable")}
preset_mesher = s.mesher
# the persistent child that invoke() uses in the UI, on the same preset (mesh from the cache)
addon = ops_mod.__name__.rsplit(".", 1)[0]
session = sys.modules[addon + ".session"].SESSION
with tempfile.TemporaryDirectory() as tmp:
    spec, _ = sys.modules[addon + ".source"].make_spec(bpy.context, "compute", tmp)
server = session.server()
server.submit(spec)
server.wait(240)
child = server.result()[0] if server.error is None else None
session.stop_server()
# a user's mesh object: a clean surface takes the fast path (gmsh) in this process
bpy.ops.mesh.primitive_torus_add(major_segments=24, minor_segments=8, minor_radius=0.3)
s.source, s.domain = "OBJECT", "SOLID"
analyzed = bpy.ops.flatbundle.analyze()
gmsh_mod = sys.modules.get("gmsh")
print("RESULT " + json.dumps({
    "module": ops_mod.__name__, "result": sorted(res), "status": s.status, "surface": surface,
    "objects": [o.name for o in bpy.data.objects], "child_error": server.error,
    "child_surface": child and child["surface"], "child_generators": child and child["generators"],
    "package_dir": str(sys.modules[ops_mod.__name__.rsplit(".", 1)[0] + ".runner"].PACKAGE_DIR),
    "scipy": sys.modules["scipy"].__file__, "cvxopt": importlib.util.find_spec("cvxopt").origin,
    "gmsh": getattr(gmsh_mod, "__file__", None), "gmsh_lib": getattr(
        getattr(gmsh_mod, "lib", None), "_name", None), "preset_mesher": preset_mesher,
    "surface_mesher": s.mesher, "surface_result": sorted(analyzed), "surface_h1": s.h1_rank,
    "numpy": sys.modules["numpy"].__version__}))
"""


def _blender_like_python(root: Path) -> Path:
    """A venv whose site-packages holds only bpy and what its wheel requires (numpy, requests,
    zstandard, cython: what Blender bundles), linked from this environment, so that scipy,
    cvxopt, pytetwild and gmsh can come only from the extension's wheels."""
    from importlib import metadata

    from packaging.requirements import Requirement

    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(root)], check=True)
    site = root / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / \
        "site-packages"
    todo, done = ["bpy"], set()
    while todo:
        dist = metadata.distribution(todo.pop())
        if dist.metadata["Name"].lower() in done:
            continue
        done.add(dist.metadata["Name"].lower())
        for req in map(Requirement, dist.requires or []):
            if req.marker is None or req.marker.evaluate({"extra": ""}):
                todo.append(req.name)
        for top in {f.parts[0] for f in dist.files if f.parts[0] not in ("..", "__pycache__")}:
            src = Path(dist.locate_file(top))
            if src.exists() and not (site / top).exists():
                (site / top).symlink_to(src)
    return root / "bin" / "python"


ENVS = sorted((REPO / "envs").glob("blender-*.txt"))


@pytest.fixture(scope="module")
def build():
    """scripts/build_extension.py as a module."""
    spec = importlib.util.spec_from_file_location("_build", REPO / "scripts" / "build_extension.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_manifest_version_range_is_what_the_environments_test(build):
    """blender_version_min is the oldest bpy of envs/, blender_version_max (exclusive) the
    minor release after the newest: every Blender in the range has an environment here."""
    m = tomllib.loads(MANIFEST.read_text())
    tested = sorted(tuple(int(x) for x in build.read_pins(f)["bpy"].split(".")) for f in ENVS)
    assert m["blender_version_min"] == ".".join(map(str, tested[0]))
    assert m["blender_version_max"] == f"{tested[-1][0]}.{tested[-1][1] + 1}.0"
    for f in ENVS:  # each file names the Blender version it stands for
        assert build.read_pins(f)["bpy"].startswith(f.stem.removeprefix("blender-") + ".")


def test_one_wheel_set_per_python(build):
    """The wheels bundled for one Python are the same for every Blender on it (one cp311 set
    serves 4.2-5.0): each environment on that Python pins the bundled packages alike, and
    the build takes the pins of the oldest Blender (whose numpy is the oldest)."""
    by_python: dict[str, list[dict[str, str]]] = {}
    for f in ENVS:
        py = re.search(r"(?m)^# python: *(\S+)", f.read_text()).group(1)
        by_python.setdefault(py, []).append({n: build.read_pins(f)[n] for n in build.BUNDLED})
    assert sorted(by_python) == sorted(build.PYTHONS)
    for py, sets in by_python.items():
        assert all(x == build.pins(py) for x in sets), (py, sets)


@pytest.mark.parametrize("name, fits", [
    ("scipy-1.15.3-cp311-cp311-win_amd64.whl", {("windows-x64", "3.11")}),
    ("scipy-1.18.1-cp313-cp313-macosx_14_0_arm64.whl", {("macos-arm64", "3.13")}),
    ("cvxopt-1.3.2-cp311-cp311-manylinux_2_17_x86_64.manylinux2014_x86_64.whl",
     {("linux-x64", "3.11")}),
    ("pytetwild-0.4.2-cp312-abi3-manylinux2014_x86_64.manylinux_2_17_x86_64.whl",
     {("linux-x64", "3.13")}),  # the stable ABI of 3.12 on, not 3.11
    ("threadpoolctl-3.7.0-py3-none-any.whl",
     {(p, py) for p in ("linux-x64", "windows-x64", "macos-arm64") for py in ("3.11", "3.13")}),
    ("scipy-1.18.1-cp313-cp313-macosx_14_0_x86_64.whl", set()),  # Intel macs: not a platform
])
def test_wheel_fits_its_platform_and_python_only(build, name, fits):
    got = {(p, py) for p in build.PLATFORMS for py in build.PYTHONS
           if build.wheel_fits(name, p, py)}
    assert got == fits


@pytest.mark.slow
@pytest.mark.bpy
def test_built_zip_installs_and_computes_the_trefoil(tmp_path):
    """The linux-x64 zip, built by scripts/build_extension.py with this bpy's validator,
    installs with Blender's extension installer into a Python that has only what Blender
    bundles, and computes the trefoil preset in the operator and in the add-on's persistent
    child (the band with three half-twists), meshed by the bundled gmsh (its library found in
    the wheel's ``.data/data/lib``, where Blender's installer leaves it), and meshes a user's
    torus object by the fast path (gmsh) too."""
    pytest.importorskip("bpy")
    built = subprocess.run([sys.executable, str(REPO / "scripts" / "build_extension.py"),
                            "--platforms", "linux-x64", "--out", str(tmp_path / "dist")],
                           capture_output=True, text=True, timeout=300)
    if built.returncode != 0 and "pip" in built.stderr and not (REPO / "wheels").exists():
        pytest.skip("the platform wheels could not be downloaded: " + built.stderr[-300:])
    assert built.returncode == 0, built.stdout + built.stderr
    zips = sorted((tmp_path / "dist").glob("flatbundle-*-linux_x64.zip"))
    assert len(zips) == 1
    with zipfile.ZipFile(zips[0]) as z:
        wheels = [n.rsplit("/", 1)[-1] for n in z.namelist() if n.endswith(".whl")]
    for tag in ("cp311-cp311", "cp313-cp313"):  # one zip for Blender 4.2-5.0 and 5.1-5.3
        assert any(w.startswith("scipy-") and tag in w for w in wheels), (tag, wheels)
    assert not any(w.startswith("numpy-") for w in wheels), wheels
    gmsh_wheels = [n for n in z.namelist() if n.rsplit("/", 1)[-1].startswith("gmsh-")]
    assert len(gmsh_wheels) == 1 and "manylinux" in gmsh_wheels[0], wheels  # py3: one for both
    with zipfile.ZipFile(zips[0]) as z, zipfile.ZipFile(z.open(gmsh_wheels[0])) as w:
        inner = w.namelist()
    assert "gmsh.py" in inner and any(n.endswith("/lib/libgmsh.so.4.15") for n in inner)
    assert not any("/share/" in n or "/include/" in n for n in inner), inner  # slimmed

    python = _blender_like_python(tmp_path / "blender-python")
    script = tmp_path / "install.py"
    script.write_text(INSTALL_SCRIPT)
    user = tmp_path / "user"
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user),
               FLATBUNDLE_CACHE=str(tmp_path / "cache"))
    env.pop("PYTHONPATH", None)
    run = subprocess.run([str(python), str(script), str(zips[0])], env=env,
                         capture_output=True, text=True, timeout=480, cwd=tmp_path)
    line = next((x for x in run.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert line, run.stdout[-2000:] + run.stderr[-2000:]
    got = json.loads(line[len("RESULT "):])
    assert got["module"].startswith("bl_ext.user_default.flatbundle.")
    assert got["package_dir"].startswith(str(user))
    site = user / "extensions" / ".local" / "lib" / \
        f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    for mod in ("scipy", "cvxopt"):  # the bundled wheels of this Python, nothing else
        assert got[mod].startswith(str(site)), (mod, got[mod])
    assert got["numpy"] == __import__("numpy").__version__
    assert got["gmsh"] == str(site / "gmsh.py"), got["gmsh"]  # from the zip, not this venv
    assert got["gmsh_lib"].startswith(str(site / "gmsh-4.15.2.data")), got["gmsh_lib"]
    assert got["preset_mesher"].startswith("gmsh"), got["preset_mesher"]
    assert got["surface_result"] == ["FINISHED"] and got["surface_h1"] == 1
    assert got["surface_mesher"].startswith("gmsh"), got["surface_mesher"]
    assert got["result"] == ["FINISHED"], got["status"]
    band = {"euler_characteristic": 0, "boundary_loops": 1, "components": 1,
            "orientable": False}
    assert got["surface"] == band, got["status"]
    assert any("surface" in name for name in got["objects"])
    assert got["child_error"] is None
    assert {k: got["child_surface"][k] for k in band} == band
    assert got["child_generators"] == ["flip around K"]
    # Mesh File reads .vtu/.msh through meshio: it and what it imports come with the zip
    for pkg in ("meshio", "rich", "pygments", "markdown_it", "mdurl"):
        assert (site / pkg).is_dir(), pkg
