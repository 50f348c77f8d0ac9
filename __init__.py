"""flatbundle: Laplacians on flat line bundles over 3-manifolds.

The repository root is both the Blender extension and the Python package ``flatbundle``.
This file stays tiny and lazy: importing ``flatbundle.core`` never imports ``bpy``; Blender
calls :func:`register` / :func:`unregister`, which import the add-on layer only then.
"""


def register() -> None:
    from .flatbundle_addon import register as _register

    _register()


def unregister() -> None:
    from .flatbundle_addon import unregister as _unregister

    _unregister()
