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
import shutil
import tempfile

import bpy
from bpy.app.handlers import persistent

from .results import apply_result, clear_results
from .runner import OPERATOR_PREFIX, clean_stale_dirs, overall_fraction
from .session import SESSION
from .source import make_spec, run_problem
from .texts import (
    CANCELLED,
    cache_cleared,
    cache_description,
    error_text,
    panel_words,
    status_bar,
)

#: prefix of the operators' temporary directories (with this process's pid, so a killed
#: Blender's are found and removed: runner.clean_stale_dirs)
TEMP_PREFIX = OPERATOR_PREFIX


class _FlatBundleJob:
    """Shared body of the two operators (``action`` set by the subclass).

    Every exit path — success, bad input, cancel, an exception in ``invoke``/``modal`` —
    removes the temporary directory, ends the progress display and clears the running
    state (:attr:`.session.Session.active`), so the buttons are usable again at once.
    """

    action = "compute"

    @classmethod
    def poll(cls, context):
        settings = getattr(context.scene, "flatbundle", None)
        if settings is None:
            return False
        problem = run_problem(settings, context, cls.action)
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
        context.scene.flatbundle.status = CANCELLED
        self.report({"WARNING"}, CANCELLED)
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
                return self._fail(context, error_text(exc))
        return self._succeed(context, name, spec, summary, arrays)

    def _succeed(self, context, name, spec, summary, arrays) -> set[str]:
        """The results into the scene (:func:`.results.apply_result`) as one undo step."""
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
            self._runner = SESSION.server()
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
            return self._fail(context, error_text(exc, starting=True))
        SESSION.begin(self)
        self._status(context, "starting")
        return {"RUNNING_MODAL"}

    def _status(self, context, text: str | None) -> None:
        if context.workspace is not None:
            context.workspace.status_text_set(
                None if text is None else status_bar(self.action, text))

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
        self.discard()
        SESSION.end(self)

    def discard(self) -> None:
        """Remove the job's temporary directory (if it has one)."""
        if getattr(self, "_tmp", None):
            shutil.rmtree(self._tmp, ignore_errors=True)

    def modal(self, context, event):
        try:
            return self._modal(context, event)
        except Exception as exc:  # a bug here must not leave the job "already running"
            with contextlib.suppress(Exception):
                if self._runner is not None and not self._runner.done:
                    self._runner.cancel()
            self._finish(context)
            return self._fail(context, error_text(exc))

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
        if runner.error:  # the child's one sentence, in the panel's words
            err = panel_words(runner.error)
            self._finish(context)
            return self._fail(context, err)
        summary, arrays = runner.result()
        self._finish(context)
        return self._succeed(context, self._name, self._spec, summary, arrays)

    def cancel(self, context):
        if getattr(self, "_runner", None) is not None:
            self._runner.cancel()
        self._finish(context)


def _redraw_panels(context) -> None:
    """Redraw the 3D Views' sidebars, so the panel's progress line follows the job."""
    screen = getattr(context, "screen", None)
    for area in getattr(screen, "areas", ()):
        if area.type == "VIEW_3D":
            area.tag_redraw()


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
        from ..core.app.query import settled_k

        settings = context.scene.flatbundle
        settings.k = settled_k(settings.k, self.index)
        settings.eigen = self.index
        mode = "EXEC_DEFAULT" if bpy.app.background or context.window is None \
            else "INVOKE_DEFAULT"
        try:
            return bpy.ops.flatbundle.compute(mode)
        except RuntimeError as exc:  # Compute's own report says why
            self.report({"ERROR"}, str(exc).strip())
            return {"CANCELLED"}


class FLATBUNDLE_OT_clear_cache(bpy.types.Operator):
    """Remove every cached tetrahedral mesh (the next run of each domain meshes it again)"""

    bl_idname = "flatbundle.clear_cache"
    bl_label = "Clear Mesh Cache"
    bl_options = {"REGISTER"}

    @classmethod
    def description(cls, context, properties):
        from ..core.meshing.cache import cache_stats

        return cache_description(cache_stats())

    def execute(self, context):
        from ..core.meshing.cache import clear_cache

        self.report({"INFO"}, cache_cleared(clear_cache()))
        return {"FINISHED"}


CLASSES = (FLATBUNDLE_OT_analyze, FLATBUNDLE_OT_compute, FLATBUNDLE_OT_use_eigenfunction,
           FLATBUNDLE_OT_clear_cache)


def cancel_active() -> None:
    """Stop the persistent child and with it a running interactive job (on unregister and
    on loading a file): no child process is left behind (:meth:`.session.Session.close`)."""
    SESSION.close()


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
