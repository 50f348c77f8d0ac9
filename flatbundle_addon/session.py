"""The add-on's state between clicks, in one object (:data:`SESSION`): the running interactive
job, the persistent solver child, and the caches the panel reads on every redraw (the preset
list and shapes, the open-mesh check). No ``bpy`` at import, no core until a cache is filled.

Every cache says what it is valid for: the preset entries for the presets folder as it is now
(file names, sizes and times: a new or edited preset refreshes them), a mesh check for the
object's name and element counts. A failed preset read is not kept (the next redraw tries
again). :meth:`Session.close` (unregister, loading a file) ends the child and drops all of it.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Any

from .runner import JobServer

#: a preset's (domain type, container): ("link-complement", "box"), ("glued", None), ...
Shape = tuple[str | None, str | None]
#: one EnumProperty item: (identifier, name, description)
Item = tuple[str, str, str]
NO_PRESETS: list[Item] = [("NONE", "(no presets)", "No presets are installed")]


def extension_site_packages() -> list[str]:
    """Blender's extension wheels directory (where bundled wheels are installed)."""
    try:
        import bpy

        base = bpy.utils.user_resource("EXTENSIONS")
    except Exception:
        return []
    ver = f"python{sys.version_info.major}.{sys.version_info.minor}"
    return [os.path.join(base, ".local", "lib", ver, "site-packages")]


def presets_state() -> tuple:
    """What the preset entries depend on: each preset file's name, size and modification
    time in the core's presets folder (empty when the core cannot be imported)."""
    try:
        from ..core.app import presets

        files = sorted(presets.PRESET_DIR.glob("*.toml"))
        return tuple((p.name, p.stat().st_size, p.stat().st_mtime_ns) for p in files)
    except Exception:
        return ()


class Session:
    """The add-on's running job, solver child and panel caches, with explicit invalidation."""

    def __init__(self) -> None:
        #: the running interactive operator (one at a time: its ``running_text()`` for the
        #: panel, ``discard()`` to remove its folder), or None
        self.active: Any = None
        self._server: JobServer | None = None
        self._presets_state: tuple | None = None
        self._items: list[Item] = []
        #: item lists handed out before the presets changed: Blender may still hold their
        #: strings, so they stay referenced for the session's life
        self._retired: list[list[Item]] = []
        self._shapes: dict[str, Shape] = {}
        self._open: tuple[tuple, str | None] | None = None

    # ---------------------------------------------------------------- the running job

    def begin(self, op: Any) -> None:
        """``op`` is the running interactive job now."""
        self.active = op

    def end(self, op: Any) -> None:
        """``op`` has ended: nothing runs any more (unless another job is the active one)."""
        if self.active is op or not self.active:
            self.active = None

    # ---------------------------------------------------------------- the solver child

    def server(self) -> JobServer:
        """The persistent child process (created on first use, started by submit)."""
        if self._server is None:
            self._server = JobServer(extra_paths=tuple(extension_site_packages()))
        return self._server

    @property
    def has_server(self) -> bool:
        return self._server is not None

    def stop_server(self) -> None:
        """End the persistent child, if any: no process and no temporary directory is left."""
        server, self._server = self._server, None
        if server is not None:
            server.stop()

    # ---------------------------------------------------------------- presets

    def _check_presets(self) -> None:
        """Drop the preset entries when the presets folder changed since they were read."""
        state = presets_state()
        if state != self._presets_state:
            if self._items:
                self._retired.append(self._items)
            self._presets_state, self._items, self._shapes = state, [], {}

    def preset_items(self) -> list[Item]:
        """Enum items (name, name, description) of the installed presets, read again when
        the presets change (every list handed out stays referenced: Blender needs stable
        strings); one "NONE" item while none can be read (not remembered either)."""
        self._check_presets()
        if not self._items:
            try:
                from ..core.app.presets import list_presets

                self._items = [(p.name, p.name, p.description or f"Preset {p.name}")
                               for p in list_presets()]
            except Exception:  # presets unavailable: the panel says so
                self._items = []
        return self._items or NO_PRESETS

    def preset_shape(self, name: str) -> Shape:
        """(domain type, container) of a preset: ("link-complement", "box" | "ball"),
        ("solid-tube", None), ("glued", None), ...; (None, None) if it cannot be read now
        (not remembered: the next call reads it again)."""
        self._check_presets()
        if name not in self._shapes:
            try:
                from ..core.app.presets import load_preset

                d = load_preset(name).domain
            except Exception:
                return None, None
            kind = d.get("type")
            self._shapes[name] = (kind, d.get("container", "box")
                                  if kind == "link-complement" else None)
        return self._shapes[name]

    # ---------------------------------------------------------------- mesh checks

    def open_problem(self, key: tuple, check: Callable[[], str | None]) -> str | None:
        """``check()``, remembered for ``key`` (the mesh's name and element counts) until
        another key is asked for."""
        if self._open is None or self._open[0] != key:
            self._open = (key, check())
        return self._open[1]

    # ---------------------------------------------------------------- the end

    def close(self) -> None:
        """Stop the child and with it a running interactive job (on unregister and on
        loading a file), remove the job's folder, and forget every cache."""
        self.stop_server()
        op, self.active = self.active, None
        if op is not None:
            op.discard()
        if self._items:
            self._retired.append(self._items)
        self._presets_state, self._items, self._shapes, self._open = None, [], {}, None


#: the add-on's one session
SESSION = Session()
