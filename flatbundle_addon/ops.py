"""Operators ``flatbundle.analyze`` and ``flatbundle.compute``.

``execute()`` blocks (scripts, tests, background mode) and runs the core job in-process;
``invoke()`` sends the same job to one child process kept alive between clicks
(:class:`.runner.JobServer`, started on first use) and polls it from a modal timer, with
progress and Esc to cancel. The child keeps its solved pipelines, so a new eigen index or class
on the same source skips meshing, topology and (same class) factorization. Esc kills the child
(the next click starts a new one); unregistering the add-on or loading a file stops it. Cancel
and failure add nothing to the scene; results become scene objects only on success, in one
undo step that the operator pushes itself (in a window, from a script and headless alike).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile

import bpy
import numpy as np
from bpy.app.handlers import persistent

from .bridge import SourceError, open_mesh_problem, source_surface
from .curve_source import curve_problem, curves_spec
from .results import apply_result, clear_results
from .runner import OPERATOR_PREFIX, JobServer, clean_stale_dirs, overall_fraction

#: prefix of the operators' temporary directories (with this process's pid, so a killed
#: Blender's are found and removed: runner.clean_stale_dirs)
TEMP_PREFIX = OPERATOR_PREFIX
_ACTIVE: dict[str, object] = {}  # the one running interactive job: {"op": operator, ...}
_SERVER: dict[str, JobServer] = {}  # the child kept alive between clicks: {"server": ...}


def job_server() -> JobServer:
    """The add-on's persistent child process (created on first use, started by submit)."""
    if "server" not in _SERVER:
        _SERVER["server"] = JobServer(extra_paths=tuple(_extension_site_packages()))
    return _SERVER["server"]


def stop_server() -> None:
    """End the persistent child, if any: no process and no temporary directory is left."""
    server = _SERVER.pop("server", None)
    if server is not None:
        server.stop()


def source_name(settings, context) -> str | None:
    """Name of the current source (active object name or preset name), or None."""
    if settings.source == "PRESET":
        return None if settings.preset in ("", "NONE") else settings.preset
    if settings.source == "FILE":
        path = bpy.path.abspath(settings.mesh_path)
        return os.path.splitext(os.path.basename(path))[0] or None
    obj = context.active_object
    return obj.name if obj is not None else None


def source_problem(settings, context) -> str | None:
    """Why the current source cannot run (cheap checks for poll/panel), or None."""
    if _ACTIVE:
        return "A Flat Bundle job is already running (press Esc to cancel it)"
    if settings.source == "PRESET":
        if settings.preset in ("", "NONE"):
            return "No presets are installed"
        return None
    if settings.source == "FILE":
        path = bpy.path.abspath(settings.mesh_path)
        if not settings.mesh_path:
            return "Choose a tetrahedral mesh file"
        if not os.path.isfile(path):
            return f"The mesh file {os.path.basename(path)!r} does not exist"
        return None
    obj = context.active_object
    if obj is None:
        return "Select a mesh or curve object first (there is no active object)"
    if obj.type == "CURVE":
        return curve_problem(obj, settings.domain)
    if obj.type != "MESH":
        return f"The active object {obj.name!r} is not a mesh or a curve"
    if not obj.modifiers and obj.mode != "EDIT":  # else the evaluated mesh is checked on run
        return open_mesh_problem(obj)
    return None


_PRESET_KINDS: dict[str, tuple[str | None, str | None]] = {}


def preset_shape(name: str) -> tuple[str | None, str | None]:
    """(domain type, container) of a preset: ("link-complement", "box" | "ball"),
    ("solid-tube", None), ("glued", None), ...; (None, None) if it cannot be read."""
    if name not in _PRESET_KINDS:
        try:
            from ..core.app.presets import load_preset

            d = load_preset(name).domain
            kind = d.get("type")
            box = d.get("container", "box") if kind == "link-complement" else None
            _PRESET_KINDS[name] = (kind, box)
        except Exception:
            _PRESET_KINDS[name] = (None, None)
    return _PRESET_KINDS[name]


def output_options(settings, obj=None) -> tuple[bool, str | None]:
    """Which display options act on the current source (``obj``: the active object): (the
    tube option, the container: "box", "ball" or None). The tube exists for presets with a
    tube or solid and for a curve object (its knot tube); a container for complements in a
    box or a ball (never for a solid, a mesh file or a closed manifold)."""
    if settings.source == "PRESET":
        kind, box = preset_shape(settings.preset)
        return kind in ("link-complement", "solid-tube", "solid-voxels"), box
    if settings.source == "OBJECT":
        curve = obj is not None and obj.type == "CURVE"
        return curve, {"BOX": "box", "BALL": "ball"}.get(settings.domain)
    return False, None


def holonomy_of(settings, name: str | None) -> list[int] | None:
    """Per-generator holonomy from the panel toggles if they belong to this source."""
    if settings.analyzed and settings.analyzed_source == name and len(settings.generators):
        return [int(g.flip) for g in settings.generators]
    return None


def phases_of(settings, name: str | None) -> list[float] | None:
    """The phase sliders' values if phases are chosen and belong to this source."""
    if (settings.use_phases and settings.analyzed and settings.analyzed_source == name
            and len(settings.phases)):
        return [float(p.value) for p in settings.phases]
    return None


def resolution_of(settings) -> str | dict:
    """The core's resolution argument: a named resolution, or for Custom the relative edge
    length with the Preview level's mesh optimization (without it fTetWild leaves flat tets,
    and the edge length barely changes the mesh)."""
    if settings.resolution == "custom":
        from ..core.meshing.domains import RESOLUTIONS

        return {**RESOLUTIONS["preview"], "edge_length_fac": float(settings.edge_length)}
    return settings.resolution


def make_spec(context, action: str, workdir: str) -> tuple[dict, str]:
    """The job spec for the panel's settings and the source's name; raises SourceError."""
    settings = context.scene.flatbundle
    problem = source_problem(settings, context)
    if problem:
        raise SourceError(problem + ".")
    name = source_name(settings, context)
    spec: dict = {"action": action, "order": int(settings.order), "k": int(settings.k),
                  "eigen": int(settings.eigen), "domain": settings.domain.lower(),
                  "crossings": "resolve" if settings.resolve_crossings else "raw",
                  "holonomy": holonomy_of(settings, name),
                  "cut": bool(settings.show_cut) and action == "compute",
                  "cut_phi": float(settings.cut_phi),
                  "cocycle": bool(settings.show_cocycle) and action == "compute",
                  "phases": phases_of(settings, name) if action == "compute" else None}
    if settings.eigen >= settings.k:
        raise SourceError(f"The eigen index {settings.eigen} must be below the number of "
                          f"eigenpairs {settings.k}.")
    if settings.source == "PRESET":
        spec["source"] = {"kind": "preset", "name": name}
        spec["resolution"] = None if settings.use_preset_resolution else resolution_of(settings)
    elif settings.source == "FILE":
        spec["source"] = {"kind": "mesh", "path": bpy.path.abspath(settings.mesh_path),
                          "name": name}
    elif context.active_object.type == "CURVE":
        spec["source"] = curves_spec(context.active_object, settings.domain,
                                     float(settings.tube_radius), workdir)
        spec["resolution"] = resolution_of(settings)
    else:
        v, f = source_surface(context, context.active_object)
        path = os.path.join(workdir, "surface.npz")
        np.savez(path, vertices=v, triangles=f)
        spec["source"] = {"kind": "surface", "path": path, "name": name}
        spec["resolution"] = resolution_of(settings)
    return spec, name


def _error_text(exc: BaseException, starting: bool = False) -> str:
    """One sentence for the user from an exception of the job (or of starting its child)."""
    from ..core.app.job import JobError

    if isinstance(exc, SourceError | JobError):
        return str(exc)
    if isinstance(exc, ImportError):
        return f"The flatbundle core is incomplete here ({exc})."
    if isinstance(exc, MemoryError):
        return "Out of memory: choose a coarser resolution or linear accuracy."
    if starting and isinstance(exc, OSError | RuntimeError):
        return f"The solver process could not start ({exc})."
    return f"Internal error ({type(exc).__name__}: {exc})."


class _FlatBundleJob:
    """Shared body of the two operators (``action`` set by the subclass).

    Every exit path — success, bad input, cancel, an exception in ``invoke``/``modal`` —
    removes the temporary directory, ends the progress display and clears the running
    state (:data:`_ACTIVE`), so the buttons are usable again at once.
    """

    action = "compute"

    @classmethod
    def poll(cls, context):
        settings = getattr(context.scene, "flatbundle", None)
        if settings is None:
            return False
        problem = source_problem(settings, context)
        if problem is None and cls.action == "compute":
            problem = compute_problem(settings, context)
        if problem:
            cls.poll_message_set(problem)
            return False
        return True

    def _fail(self, context, message: str) -> set[str]:
        settings = context.scene.flatbundle
        clear_results(settings, self.action)
        settings.status = message
        self.report({"ERROR"}, message)
        return {"CANCELLED"}

    def _cancelled(self, context) -> set[str]:
        context.scene.flatbundle.status = "Cancelled: nothing was added."
        self.report({"WARNING"}, "Cancelled: nothing was added.")
        return {"CANCELLED"}

    def execute(self, context):
        from ..core.app.job import run_job
        from ..core.progress import Cancelled

        with tempfile.TemporaryDirectory(prefix=TEMP_PREFIX) as tmp:
            try:
                spec, name = make_spec(context, self.action, tmp)
                summary, arrays = run_job(spec)
            except Cancelled:
                return self._cancelled(context)
            except (Exception, SystemExit) as exc:  # bad input or a bug: one report, no exit
                return self._fail(context, _error_text(exc))
        self._undo_step(before=True)
        self.report({"INFO"}, apply_result(context, name, spec, summary, arrays))
        self._undo_step()
        return {"FINISHED"}

    def _undo_step(self, before: bool = False) -> None:
        """Make the change one undo step in every mode (the operators have no ``UNDO`` flag,
        so no caller pushes a second one). Headless, the undo stack may not exist yet or hold
        only the current state: then the state before the change is pushed first."""
        if before:
            if bpy.app.background and not bpy.ops.ed.undo.poll():
                bpy.ops.ed.undo_push(message=f"Before Flat Bundle {self.action.title()}")
            return
        bpy.ops.ed.undo_push(message=f"Flat Bundle {self.action.title()}")

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        return self.start_modal(context)

    def start_modal(self, context):
        """Send the job to the child and start polling it; on any failure nothing is left
        (no temporary directory, no timer, no running state, no request in the child)."""
        self._tmp = tempfile.mkdtemp(prefix=TEMP_PREFIX)
        self._runner = self._timer = None
        submitted = False
        try:
            self._spec, self._name = make_spec(context, self.action, self._tmp)
            self._runner = job_server()
            self._runner.submit(self._spec)
            submitted = True
            wm = context.window_manager
            self._timer = wm.event_timer_add(0.2, window=context.window)
            wm.modal_handler_add(self)
            wm.progress_begin(0, 100)
        except Exception as exc:
            if submitted:
                self._runner.cancel()
            self._finish(context)
            return self._fail(context, _error_text(exc, starting=True))
        _ACTIVE["op"] = self
        self._status(context, "starting")
        return {"RUNNING_MODAL"}

    def _status(self, context, text: str | None) -> None:
        if context.workspace is not None:
            context.workspace.status_text_set(
                None if text is None else f"Flat Bundle {self.action}: {text} (Esc to cancel)")

    def running_text(self) -> str:
        """What the running job does now (the panel shows it while the job runs)."""
        runner = getattr(self, "_runner", None)
        return "Starting…" if runner is None else runner.progress_text()

    def _finish(self, context) -> None:
        """End the interactive job's display and state; safe to call twice or half-started."""
        wm = context.window_manager
        with contextlib.suppress(Exception):
            if getattr(self, "_timer", None) is not None:
                wm.event_timer_remove(self._timer)
        self._timer = None
        with contextlib.suppress(Exception):
            wm.progress_end()
        with contextlib.suppress(Exception):
            self._status(context, None)
        if getattr(self, "_tmp", None):
            shutil.rmtree(self._tmp, ignore_errors=True)
        if _ACTIVE.get("op") is self or not _ACTIVE.get("op"):
            _ACTIVE.clear()

    def modal(self, context, event):
        try:
            return self._modal(context, event)
        except Exception as exc:  # a bug here must not leave the job "already running"
            with contextlib.suppress(Exception):
                if self._runner is not None and not self._runner.done:
                    self._runner.cancel()
            self._finish(context)
            return self._fail(context, _error_text(exc))

    def _modal(self, context, event):
        runner = self._runner
        if event.type == "ESC":
            runner.cancel()
            self._finish(context)
            return self._cancelled(context)
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        done = runner.poll()
        context.window_manager.progress_update(
            int(100 * overall_fraction(runner.stage, runner.fraction)))
        self._status(context, runner.progress_text())
        _redraw_panels(context)
        if not done:
            return {"PASS_THROUGH"}
        if runner.cancelled:  # the child was stopped (add-on unregistered, file loaded)
            self._finish(context)
            return self._cancelled(context)
        if runner.error:
            err = runner.error
            self._finish(context)
            return self._fail(context, err)
        summary, arrays = runner.result()
        self._finish(context)
        self._undo_step(before=True)
        self.report({"INFO"}, apply_result(context, self._name, self._spec, summary, arrays))
        self._undo_step()
        return {"FINISHED"}

    def cancel(self, context):
        if getattr(self, "_runner", None) is not None:
            self._runner.cancel()
        self._finish(context)


def running_job():
    """The running interactive operator (its :meth:`running_text`), or None."""
    return _ACTIVE.get("op")


def _redraw_panels(context) -> None:
    """Redraw the 3D Views' sidebars, so the panel's progress line follows the job."""
    screen = getattr(context, "screen", None)
    for area in getattr(screen, "areas", ()):
        if area.type == "VIEW_3D":
            area.tag_redraw()


def compute_problem(settings, context) -> str | None:
    """Why Compute cannot run although the source is fine (b_1 = 0 after Analyze), or None."""
    name = source_name(settings, context)
    if phases_of(settings, name) is not None:
        return None if settings.eigen < settings.k else (
            "The eigen index must be below the number of eigenpairs")
    if settings.analyzed and settings.analyzed_source == name and not len(settings.generators):
        return "This domain has H^1(M; Z2) = 0, so there is no nontrivial real bundle"
    if settings.eigen >= settings.k:
        return "The eigen index must be below the number of eigenpairs"
    return None


def _extension_site_packages() -> list[str]:
    """Blender's extension wheels directory (where bundled wheels are installed)."""
    import sys

    try:
        base = bpy.utils.user_resource("EXTENSIONS")
    except Exception:
        return []
    ver = f"python{sys.version_info.major}.{sys.version_info.minor}"
    return [os.path.join(base, ".local", "lib", ver, "site-packages")]


class FLATBUNDLE_OT_analyze(_FlatBundleJob, bpy.types.Operator):
    """Mesh the domain and compute its first homology and the Z2 cohomology generators"""

    bl_idname = "flatbundle.analyze"
    bl_label = "Analyze"
    bl_options = {"REGISTER"}  # its own undo step: _undo_step
    action = "analyze"


class FLATBUNDLE_OT_compute(_FlatBundleJob, bpy.types.Operator):
    """Compute the twisted Laplacian's spectrum and add the eigenfunction's zero surface"""

    bl_idname = "flatbundle.compute"
    bl_label = "Compute Surface"
    bl_options = {"REGISTER"}  # its own undo step: _undo_step
    action = "compute"


class FLATBUNDLE_OT_use_eigenfunction(bpy.types.Operator):
    """Compute the surface of this eigenfunction instead (its eigenvalue is nearly equal to
    the chosen one's, so either surface is as good)"""

    bl_idname = "flatbundle.use_eigenfunction"
    bl_label = "Use Eigenfunction"
    bl_options = {"REGISTER", "INTERNAL"}

    index: bpy.props.IntProperty(name="Eigenfunction", min=0, max=99,
                                 description="Index of the eigenfunction to use (0 = lowest)")

    def execute(self, context):
        settings = context.scene.flatbundle
        settings.k = max(settings.k, self.index + 1)
        settings.eigen = self.index
        mode = "EXEC_DEFAULT" if bpy.app.background or context.window is None \
            else "INVOKE_DEFAULT"
        try:
            return bpy.ops.flatbundle.compute(mode)
        except RuntimeError as exc:  # Compute's own report says why
            self.report({"ERROR"}, str(exc).strip())
            return {"CANCELLED"}


def _megabytes(n: int) -> str:
    return f"{n / 2**20:.1f} MB"


class FLATBUNDLE_OT_clear_cache(bpy.types.Operator):
    """Remove every cached tetrahedral mesh (the next run of each domain meshes it again)"""

    bl_idname = "flatbundle.clear_cache"
    bl_label = "Clear Mesh Cache"
    bl_options = {"REGISTER"}

    @classmethod
    def description(cls, context, properties):
        from ..core.meshing.cache import cache_stats

        st = cache_stats()
        return (f"Remove the {st['entries']} cached tetrahedral meshes "
                f"({_megabytes(st['bytes'])}, kept in {st['folder']}, at most "
                f"{_megabytes(st['limit_bytes'])}); the next run of each domain meshes it "
                "again")

    def execute(self, context):
        from ..core.meshing.cache import clear_cache

        done = clear_cache()
        self.report({"INFO"}, f"Removed {done['removed']} cached meshes "
                              f"({_megabytes(done['bytes'])}) from {done['folder']}.")
        return {"FINISHED"}


CLASSES = (FLATBUNDLE_OT_analyze, FLATBUNDLE_OT_compute, FLATBUNDLE_OT_use_eigenfunction,
           FLATBUNDLE_OT_clear_cache)


def cancel_active() -> None:
    """Stop the persistent child and with it a running interactive job (on unregister and
    on loading a file): no child process is left behind."""
    stop_server()
    op = _ACTIVE.get("op")
    if op is not None and getattr(op, "_tmp", None):
        shutil.rmtree(op._tmp, ignore_errors=True)
    _ACTIVE.clear()


@persistent
def _stop_on_load(*_args) -> None:
    """``load_pre``: a new file has other sources; the child's cached pipelines go with it."""
    cancel_active()


def register_handlers() -> None:
    clean_stale_dirs()  # what a killed Blender left behind
    if _stop_on_load not in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.append(_stop_on_load)


def unregister_handlers() -> None:
    while _stop_on_load in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.remove(_stop_on_load)
