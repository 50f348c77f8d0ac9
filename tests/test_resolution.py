"""The resolution as a value (issue 22, A): one parser at the edge, read by the meshers below."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from flatbundle.core.app import adaptive, job
from flatbundle.core.app.cli import main
from flatbundle.core.app.meshplan import ADAPTIVE_START, MeshPlan
from flatbundle.core.app.presets import build_preset_domain
from flatbundle.core.app.source_spec import open_source
from flatbundle.core.meshing import user_surfaces
from flatbundle.core.meshing.resolution import (
    LEVELS,
    MESH_KEYS,
    RESOLUTIONS,
    Resolution,
    ResolutionError,
)

SURFACE = "tests/fixtures/surfaces/torus.stl"
CUSTOM = {"edge_length_fac": 0.07, "optimize": True, "num_opt_iter": 3}


# ---------------------------------------------------------------------- the parser
@pytest.mark.parametrize("value, level, sizes, count", [
    (None, None, None, None),
    *[(name, name, None, None) for name in LEVELS],
    (CUSTOM, None, tuple(CUSTOM.items()), None),
    ({}, None, (), None),
    (6, None, None, 6),
    (0.05, None, None, 0.05),
    ("6", None, None, 6),
    ("0.05", None, None, 0.05),
])
def test_every_accepted_form(value, level, sizes, count):
    r = Resolution.parse(value)
    assert (r.level, r.sizes, r.count) == (level, sizes, count)
    assert Resolution.parse(r) is r  # a Resolution passes as it is
    assert r.given == (value is not None)
    assert Resolution.parse(r.wire()) == r  # the spelling comes back
    with pytest.raises(AttributeError):  # frozen
        r.level = "fine"


@pytest.mark.parametrize("value, field", [
    ("ultra", "resolution"), ("adaptive", "resolution"), ("", "resolution"),
    (0, "resolution"), (-2, "resolution"), ("-1", "resolution"), (math.nan, "resolution"),
    (math.inf, "resolution"), (True, "resolution"), ([1], "resolution"),
    ({"edgelen": 0.1}, "resolution.edgelen"), ({"edge_length_fac": "x"},
                                               "resolution.edge_length_fac"),
])
def test_every_refusal_names_its_field_value_and_what_is_allowed(value, field):
    with pytest.raises(ResolutionError) as err:
        Resolution.parse(value)
    e = err.value
    assert e.field == field and e.allowed
    assert e.value is value or e.value == (value.get(field.split(".")[-1])
                                           if isinstance(value, dict) else value)
    assert "\n" not in str(e) and "--" not in str(e)  # one line, no CLI flag


def test_what_each_mesher_reads():
    assert Resolution().tetwild_params() == RESOLUTIONS["default"]
    assert Resolution("fine").tetwild_params(num_threads=2, epsilon=None) == {
        **RESOLUTIONS["fine"], "num_threads": 2}
    assert Resolution.parse(CUSTOM).tetwild_params() == CUSTOM  # custom: the sizes alone
    assert Resolution("coarse").scaled(0.5).tetwild_params()["edge_length_fac"] == 0.04
    assert Resolution("coarse").scaled(0.5).level == "coarse"
    V = np.array([[0, 0, 0], [3, 4, 0.0]])
    assert Resolution("preview").gmsh_size(V) == pytest.approx(0.05 * 5)
    assert Resolution.parse({"edge_length_abs": 0.2}).gmsh_size(V) == 0.2
    assert Resolution("fine").glued == "fine" and Resolution.parse(8).glued == 8
    assert Resolution().glued is None  # the manifold's own default
    assert Resolution().over("preview") == Resolution("preview")
    assert Resolution("fine").over("preview") == Resolution("fine")
    with pytest.raises(ResolutionError, match="does not apply to a domain meshed from"):
        Resolution.parse(6).tetwild_params()
    assert set(MESH_KEYS) >= {k for p in RESOLUTIONS.values() for k in p}


# ---------------------------------------------------------------------- glued + custom
def test_custom_sizes_on_a_glued_manifold_are_refused_not_replaced():
    """Before: a preset of a glued manifold silently took its own level for a custom dict."""
    with pytest.raises(ResolutionError, match="do not apply to a glued manifold") as err:
        build_preset_domain("torus3", resolution=Resolution.parse(CUSTOM))
    assert err.value.field == "resolution" and err.value.value == CUSTOM
    with pytest.raises(ResolutionError, match="do not apply to a glued manifold"):
        open_source("halfturn", CUSTOM)
    assert build_preset_domain("torus3", resolution=Resolution.parse(3)).mesh.n_tets == 6 * 27


def test_a_glued_count_on_a_generated_domain_is_refused():
    with pytest.raises(ResolutionError, match="does not apply"):
        build_preset_domain("trefoil", resolution=Resolution.parse(6))


def test_the_job_refuses_custom_sizes_for_a_glued_preset():
    spec = {"action": "analyze", "source": {"kind": "preset", "name": "torus3"},
            "resolution": CUSTOM}
    with pytest.raises(job.JobError, match="glued manifold"):
        job.run_job(spec)


# ---------------------------------------------------------------------- the strategy
def test_adaptive_is_a_strategy_over_a_base_resolution():
    plan = MeshPlan.parse("adaptive")
    assert plan.adaptive and plan.resolution == ADAPTIVE_START == Resolution("coarse")
    assert MeshPlan.parse(plan) is plan
    uniform = MeshPlan.parse("fine")
    assert not uniform.adaptive and uniform.resolution == Resolution("fine")
    assert MeshPlan.parse(None) == MeshPlan()
    with pytest.raises(ResolutionError):
        MeshPlan.parse("adaptivee")


def test_sources_does_not_import_adaptive():
    """The strategy runs over sources: sources.py imports no adaptive (no import circle)."""
    import ast
    import inspect

    from flatbundle.core.app import sources

    tree = ast.parse(inspect.getsource(sources))
    names = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert "adaptive" not in names


# ---------------------------------------------------------------------- one parse
def _spy_parse(monkeypatch) -> list:
    """Every Resolution.parse of a value that is not a Resolution yet: (value, its caller,
    the caller's caller)."""
    import sys

    calls: list = []
    real = Resolution.parse.__func__

    def parse(cls, value):
        if not isinstance(value, Resolution):
            calls.append((value, sys._getframe(1).f_code.co_qualname,
                          sys._getframe(2).f_code.co_qualname))
        return real(cls, value)

    monkeypatch.setattr(Resolution, "parse", classmethod(parse))
    return calls


class _Stop(ValueError):
    pass


def _stop_at_the_mesher(monkeypatch) -> dict:
    """The surface mesher replaced by one that records its keywords (the dict returned) and
    stops the run."""
    got: dict = {}

    def surface_domain(V, F, which, **kw):
        got.update(kw)
        raise _Stop("stop")

    monkeypatch.setattr(user_surfaces, "surface_domain", surface_domain)
    return got


def test_the_cli_parses_once_and_the_mesher_receives_the_value(monkeypatch, capsys):
    calls = _spy_parse(monkeypatch)
    got = _stop_at_the_mesher(monkeypatch)
    assert main(["info", SURFACE, "--resolution", "preview"]) == 2
    assert "stop" in capsys.readouterr().err
    assert got["resolution"] == Resolution("preview")
    assert calls == [("preview", "MeshPlan.parse", "_plan")]  # at the edge, once; none below


def test_the_job_parses_once_at_its_door(monkeypatch):
    custom = Resolution.parse(CUSTOM)
    calls = _spy_parse(monkeypatch)
    got = _stop_at_the_mesher(monkeypatch)
    from flatbundle.core.app import sources

    monkeypatch.setattr(sources, "surface_arrays", lambda path: (None, None))
    spec = {"action": "analyze", "source": {"kind": "surface", "path": "x.npz"},
            "domain": "solid", "resolution": CUSTOM}
    with pytest.raises(job.JobError, match="Stop"):
        job.run_job(spec)
    assert got["resolution"] == custom
    # checked at the door by the one parser, built once for the source; none below the job
    assert [c[1:] for c in calls] == [("MeshPlan.parse", "_resolution_ok"),
                                      ("MeshPlan.parse", "SourceSpec.from_json")]


def test_the_job_refuses_a_bad_resolution_before_any_work():
    for bad in ("ultra", 0, {"edgelen": 1}):
        spec = {"source": {"kind": "preset", "name": "trefoil"}, "resolution": bad}
        with pytest.raises(job.JobError, match="'resolution' must be"):
            job.check_spec(spec)


def test_the_adaptive_strategy_meshes_at_its_base_resolution(monkeypatch):
    seen = []

    def remesher(arg, *a):
        def mesh(res, sf):
            seen.append(res)
            raise _Stop("stop")
        return mesh, None

    monkeypatch.setattr(adaptive, "_remesher", remesher)
    with pytest.raises(_Stop):
        adaptive.adaptive_source("hopf-link", start=Resolution("preview"))
    assert seen == [Resolution("preview")]


def test_the_panels_levels_are_the_cores_and_custom_is_the_cores_value():
    """The add-on's Resolution items are the core's levels (plus the adaptive strategy and
    Custom), and Custom's wire form parses back to the value the core builds for it."""
    from flatbundle.core.meshing.resolution import LEVELS, RESOLUTIONS
    from flatbundle.flatbundle_addon.spec import RESOLUTION_ITEMS, resolution_of

    assert tuple(i[0] for i in RESOLUTION_ITEMS) == (*LEVELS, "adaptive", "custom")
    wire = resolution_of(SimpleNamespace(resolution="custom", edge_length=0.07))
    assert wire == {**RESOLUTIONS["preview"], "edge_length_fac": 0.07}
    r = Resolution.parse(wire)
    assert r.tetwild_params() == Resolution.custom_edge(0.07).tetwild_params()
    assert resolution_of(SimpleNamespace(resolution="fine", edge_length=0.07)) == "fine"
