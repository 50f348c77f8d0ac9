"""gmsh meshing of generated surfaces (knot / link tubes in a box or a ball): homology, boundary,
exact volume, determinism, trefoil zero surfaces (Fig. 4), Hopf classes by component; and the
smooth unknot tube in the flat 3-torus (periodic gmsh mesh glued exactly)."""

import numpy as np
import pytest

from flatbundle.core.app import presets as ps
from flatbundle.core.mesh.domain import Domain
from flatbundle.core.mesh.quality import mesh_quality
from flatbundle.core.meshing import curves as cv
from flatbundle.core.meshing import domains as dm
from flatbundle.core.meshing import knots as kn
from flatbundle.core.meshing.cache import mesh_cache_key
from flatbundle.core.meshing.gmsh_bridge import gmsh_available, gmsh_unavailable_reason
from flatbundle.core.meshing.resolution import Resolution
from flatbundle.core.meshing.surfaces import box_surface

COARSE = Resolution("coarse")

pytestmark = pytest.mark.skipif(not gmsh_available(), reason=str(gmsh_unavailable_reason()))


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("FLATBUNDLE_CACHE", str(tmp_path_factory.mktemp("gmsh-cache")))
    yield
    mp.undo()


def _exact_box_minus_tubes(d: Domain) -> float:
    """Box volume minus the Pappus volume of the polygonal tubes (independent of the mesh),
    with the points per ring the level gives them (:func:`dm.tube_segments`)."""
    seg = dm.tube_segments(d.tube_radius, 12, d.info["gmsh_size"])
    return float(np.prod(d.box[1] - d.box[0])) - kn.tube_volume_exact(d.curves, d.tube_radius,
                                                                        seg)


@pytest.fixture(scope="module")
def trefoil(cache):
    return ps.build_preset_domain("trefoil", resolution=COARSE)


def test_trefoil_complement_via_gmsh(trefoil):
    from flatbundle.core.stages.topology.homology import compute_topology

    d = trefoil
    assert d.info["mesher"] == "gmsh" and d.summary()["mesher"] == "gmsh"
    assert d.mesh.n_components == 1 and d.mesh.n_boundary_components == 2
    vol = d.mesh.euclidean_volumes.sum()
    assert abs(vol - d.expected_volume) / d.expected_volume < 1e-9  # surfaces kept exactly
    assert abs(vol - _exact_box_minus_tubes(d)) / vol < 0.01
    t = compute_topology(d.mesh)
    assert t.h1_rank == 1 and tuple(t.h1_torsion) == ()
    q = mesh_quality(d.mesh)
    assert q["min_dihedral_deg"] > 5  # the Netgen optimizer removes slivers


def test_tube_sampling_follows_the_level_edge_length():
    """A gmsh tube has m = clamp(⌊2πr / (TUBE_EDGE_RATIO·h)⌋, TUBE_MIN_SEGMENTS, segments)
    points per ring, rings GMSH_RING_RATIO × 2πr/m apart: the trefoil family (r = 0.4) keeps
    12 at preview (h ≈ 0.79), a 0.2 tube (a Blender curve's bevel) gets 6 there; the tube is
    the polygonal one of that m (Pappus volume); an adaptive size field's finest size sets m."""
    assert dm.tube_segments(0.4, 12, 0.788) == 12
    assert dm.tube_segments(0.2, 12, 0.749) == 6
    assert dm.tube_segments(0.2, 12, 0.4) == 12  # finer levels: the requested 12
    assert dm.tube_segments(0.01, 12, 1.0) == dm.TUBE_MIN_SEGMENTS
    assert dm.tube_segments(0.2, 4, 10.0) == 4 and dm.tube_segments(0.2, 12, None) == 12
    for r, h in ((0.2, 0.749), (0.3, 0.9), (0.2, 0.3)):
        m = dm.tube_segments(r, 12, h)
        assert m == 12 or 2 * np.pi * r / m >= dm.TUBE_EDGE_RATIO * h
        assert m in (dm.TUBE_MIN_SEGMENTS, 12) or 2 * np.pi * r / (m + 1) < dm.TUBE_EDGE_RATIO * h
    c = cv.trefoil(2.5)[0]
    V, F = dm.gmsh_tube(c, 0.2, 12, 0.749)
    rings = int(np.ceil(kn.curve_length(c) / (dm.GMSH_RING_RATIO * 2 * np.pi * 0.2 / 6)))
    assert V.shape == (6 * rings, 3) and len(F) == 2 * 6 * rings
    assert np.isclose(kn.enclosed_volume(V, F), kn.tube_volume_exact([c], 0.2, 6), rtol=0.01)
    # adaptive meshing: the points per ring follow the size field's finest size, the rings
    # the level's (12 × as many vertices as rings 1.5 × 2π·0.2/12 apart)
    V, _ = dm.gmsh_tube(c, 0.2, 12, 0.749, finest=0.1)
    rings = int(np.ceil(kn.curve_length(c) / (dm.GMSH_RING_RATIO * 2 * np.pi * 0.2 / 12)))
    assert V.shape == (12 * rings, 3)


def test_gmsh_is_deterministic_and_cache_keyed_by_mesher(tmp_path, monkeypatch):
    monkeypatch.setenv("FLATBUNDLE_CACHE", str(tmp_path))
    cs = cv.unknot(1.0, 96)
    a = dm.link_complement(cs, 0.3, 10, margin_abs=0.6, resolution=COARSE, use_cache=False)
    b = dm.link_complement(cs, 0.3, 10, margin_abs=0.6, resolution=COARSE)
    assert a.info["mesher"] == b.info["mesher"] == "gmsh" and b.info["cached"] is False
    np.testing.assert_array_equal(a.mesh.points, b.mesh.points)
    np.testing.assert_array_equal(a.mesh.tets, b.mesh.tets)
    c = dm.link_complement(cs, 0.3, 10, margin_abs=0.6, resolution=COARSE)
    assert c.info["cached"] is True
    np.testing.assert_array_equal(c.mesh.tets, a.mesh.tets)
    tw = mesh_cache_key(np.zeros((3, 3)), np.zeros((1, 3), int), {"mesher": "tetwild"})
    gm = mesh_cache_key(np.zeros((3, 3)), np.zeros((1, 3), int), {"mesher": "gmsh"})
    assert tw != gm
    with pytest.raises(dm.MeshError, match="unknown mesher"):
        dm.link_complement(cs, 0.3, 10, resolution=COARSE, mesher="netgen")


def test_hopf_link_in_ball_via_gmsh(cache):
    from flatbundle.core.app.pipeline import Pipeline
    from flatbundle.core.stages.topology.naming import (
        class_name,
        holonomy_for_flips,
        loop_holonomies,
    )

    d = ps.build_preset_domain("hopf-link", resolution=COARSE)
    assert d.info["mesher"] == "gmsh" and d.kind == "ball-complement"
    assert d.mesh.n_boundary_components == 3
    pipe = Pipeline(d.mesh)
    assert pipe.topology.h1_rank == 2 and pipe.topology.n_z2 == 2  # Z², 4 real bundles
    assert abs(d.mesh.euclidean_volumes.sum() - d.expected_volume) / d.expected_volume < 1e-9
    H = loop_holonomies(d.mesh, pipe.topology.z2_cocycles, d.loops)
    names = d.component_names
    seen = {}
    for flips in ([0], [1], [0, 1]):
        h = holonomy_for_flips(H, flips)
        name = class_name(H, h, names)
        assert name == "flip around " + ", ".join(names[j] for j in flips)
        topo = pipe.run(h, order=1, k=2).surface.topology()
        assert topo["watertight"] and topo["boundary_on_dM"]
        seen[name] = topo
    one = seen["flip around A"]
    assert one["euler_characteristic"] == 0 and one["boundary_loops"] == 2 and one["orientable"]


@pytest.mark.parametrize("name, chi, orientable", [
    ("trefoil", 0, False),  # a band with three half-twists
    ("trefoil-elongated", -1, True),  # a genus-1 Seifert surface
])
def test_trefoil_zero_surfaces_via_gmsh(cache, trefoil, name, chi, orientable):
    from flatbundle.core.app.pipeline import Pipeline

    d = trefoil if name == "trefoil" else ps.build_preset_domain(name, resolution=COARSE)
    assert d.info["mesher"] == "gmsh"
    topo = Pipeline(d.mesh).run([1], order=1, k=2).surface.topology()
    assert topo["boundary_loops"] == 1 and topo["components"] == 1
    assert topo["euler_characteristic"] == chi and topo["orientable"] == orientable
    assert topo["watertight"] and topo["boundary_on_dM"]


def test_solid_tube_via_gmsh(cache):
    from flatbundle.core.stages.topology.homology import compute_topology

    d = ps.build_preset_domain("solid-torus", resolution=COARSE)
    assert d.info["mesher"] == "gmsh" and d.mesh.n_boundary_components == 1
    exact = kn.tube_volume_exact(d.curves, d.tube_radius, 16)
    assert abs(d.mesh.euclidean_volumes.sum() - exact) / exact < 0.01
    assert compute_topology(d.mesh).h1_rank == 1


def test_user_surfaces_keep_tetwild_unless_asked(cache):
    s = box_surface([0, 0, 0], [1, 1, 1])
    assert dm.resolve_mesher("auto", generated=False) == "tetwild"
    d = dm.complement_in_box([s], margin_abs=0.5, resolution=COARSE, mesher="gmsh")
    assert d.info["mesher"] == "gmsh" and d.mesh.n_boundary_components == 2
    assert abs(d.mesh.euclidean_volumes.sum() - 7.0) < 1e-9


def test_torus3_smooth_unknot(cache):
    """Periodic gmsh mesh of the cube minus a round solid torus, glued: the cube's faces all
    identified (the only boundary left is the tube), H_1 = Z⁴, volume 1 − 2π²Rr² within 1 %."""
    from flatbundle.core.manifolds.catalog import glued_manifold
    from flatbundle.core.stages.topology.homology import compute_topology

    mesh = glued_manifold("torus3-unknot-smooth", "coarse")
    assert mesh.glued and mesh.n_components == 1 and mesh.n_boundary_components == 1
    bnd = mesh.points[mesh.boundary_faces].reshape(-1, 3)  # tube vertices: not identified
    dist = np.hypot(np.hypot(bnd[:, 0] - 0.5, bnd[:, 1] - 0.5) - 0.25, bnd[:, 2] - 0.5)
    np.testing.assert_allclose(dist, 0.09, rtol=1e-6)  # on the torus surface
    t = compute_topology(mesh)
    assert t.h1_rank == 4 and tuple(t.h1_torsion) == ()
    exact = 1 - 2 * np.pi**2 * 0.25 * 0.09**2
    assert abs(mesh.euclidean_volumes.sum() - exact) / exact < 0.01


def test_gmsh_loads_its_library_from_the_wheels_data_folder(tmp_path):
    """As Blender's extension installer leaves the wheel: gmsh.py in site-packages and libgmsh
    in ``gmsh-<v>.data/data/lib`` (where gmsh.py does not look); the core finds it there and
    gmsh meshes. In a fresh interpreter whose only gmsh is that folder."""
    import os
    import subprocess
    import sys
    from importlib.util import find_spec
    from pathlib import Path

    import gmsh

    site = tmp_path / "site-packages"
    lib = site / "gmsh-4.15.2.data" / "data" / "lib"
    lib.mkdir(parents=True)
    (site / "gmsh.py").write_bytes(Path(find_spec("gmsh").origin).read_bytes())
    (lib / Path(gmsh.lib._name).name).symlink_to(gmsh.lib._name)
    code = ("import json; from flatbundle.core.meshing import gmsh_bridge as g; "
            "m = g.load_gmsh(); m.initialize(readConfigFiles=False); m.finalize(); "
            "print(json.dumps([m.__file__, m.lib._name, g.wheel_library()]))")
    paths = [str(site), *os.environ.get("PYTHONPATH", "").split(os.pathsep)]
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": os.pathsep.join(paths)}, timeout=60)
    assert run.returncode == 0, run.stderr[-1000:]
    module, loaded, found = __import__("json").loads(run.stdout.splitlines()[-1])
    assert module == str(site / "gmsh.py")
    assert loaded == found == str(lib / Path(gmsh.lib._name).name)
