"""The Blender layer of flatbundle: properties, sidebar panel, operators, scene <-> numpy.

No mathematics here: every computation is a call into ``..core`` (relative imports, so the
package works both as ``flatbundle`` and as ``bl_ext.<repo>.flatbundle``). Importing this
package imports no ``bpy``: the bpy-free modules (:mod:`.spec`, :mod:`.texts`,
:mod:`.session`, :mod:`.runner`) load in plain Python; :func:`register` loads the rest.
"""

from __future__ import annotations


def registered_classes() -> tuple:
    """The operator and panel classes :func:`register` registers, in order."""
    from . import ops, panel

    return (*ops.CLASSES, *panel.CLASSES)


def register() -> None:
    import bpy

    from . import ops, props

    props.register()
    for cls in registered_classes():
        bpy.utils.register_class(cls)
    ops.register_handlers()


def unregister() -> None:
    import bpy

    from . import ops, props

    ops.unregister_handlers()
    ops.cancel_active()
    for cls in reversed(registered_classes()):
        bpy.utils.unregister_class(cls)
    props.unregister()
