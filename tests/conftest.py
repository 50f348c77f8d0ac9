"""Shared fixtures. Core tests never import bpy: the Blender fixtures import it on first use."""

from __future__ import annotations

import pytest


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "bpy: needs the bpy module (Blender as a Python module)")
    config.addinivalue_line("markers", "slow: takes more than a few seconds")


@pytest.fixture(scope="session")
def bpy_module():
    """The bpy module with the flatbundle add-on registered once for the whole session."""
    bpy = pytest.importorskip("bpy")
    import flatbundle

    if not hasattr(bpy.types.Scene, "flatbundle"):
        flatbundle.register()
    yield bpy
    if hasattr(bpy.types.Scene, "flatbundle"):
        flatbundle.unregister()


@pytest.fixture
def blender(bpy_module):
    """A fresh empty scene per test (Molecular Nodes' habit: reset the homefile each time)."""
    bpy = bpy_module
    bpy.ops.wm.read_homefile(use_empty=True)
    return bpy
