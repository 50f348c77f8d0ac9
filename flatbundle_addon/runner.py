"""Run core jobs in a child process and poll them without blocking (no bpy here).

pytetwild holds the GIL for the whole meshing, so a thread would freeze Blender: the jobs run in
a child Python (``sys.executable``: Blender's own interpreter inside Blender) that imports the
package from :data:`PACKAGE_DIR` (``_BOOT``) and runs :mod:`..core.app.child`:

* :class:`JobServer` (the add-on's): one child kept alive between clicks
  (``child --serve WORKDIR``). Requests go to its stdin, one JSON line each; it keeps the
  solved Pipelines of the last sources, so a new eigen index or class is answered without
  meshing, topology or (same class) factorization again.
* :class:`JobRunner`: one child per job (``job SPEC.json OUT_DIR``), for scripts and for
  comparison.

Either way the child writes one JSON object per line to stdout (redirected to
``WORKDIR/progress.jsonl``) and its results to ``result.json`` / ``result.npz``; the parent
polls those files from a modal timer: no threads, and no pipe is read.

The child finds the package through ``PYTHONPATH`` (the package's parent directory) and the
extension wheels through Blender's extension ``site-packages``; nothing is inserted into
``sys.path`` of the parent. It lives in its own process group, killed as a whole, and ends
when its parent dies (``FLATBUNDLE_PARENT_PID``, :func:`..core.app.server.watch_parent`),
also in the middle of fTetWild (which holds the GIL): a watchdog process
(:mod:`..core.app.watchdog`) kills it and removes its folder, where its temporary files live
too (``WORKDIR/tmp`` is its ``TMPDIR``); folders a killed Blender still leaves behind are
removed at the next start (:func:`clean_stale_dirs`).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .texts import job_error_text

#: directory of the package (the extension root): ``.../flatbundle`` or the dev checkout
PACKAGE_DIR = Path(__file__).resolve().parents[1]

#: the add-on's temporary folders carry the pid of the process that made them:
#: ``flatbundle-<pid>-*`` (an operator's) and ``flatbundle-job-<pid>-*`` (a child's workdir)
OPERATOR_PREFIX = f"flatbundle-{os.getpid()}-"
JOB_PREFIX = f"flatbundle-job-{os.getpid()}-"
_OWNED = re.compile(r"flatbundle-(?:job-)?(\d+)-")


def _watchdog():
    """``core/app/watchdog.py`` loaded by its path, as the child runs it: standard library
    only, so registering the add-on (which cleans stale folders) imports no numpy or scipy
    (importing it through the package would run ``core/__init__``)."""
    import importlib.util

    name = "flatbundle_addon_watchdog"
    if name not in sys.modules:
        path = Path(__file__).resolve().parent.parent / "core" / "app" / "watchdog.py"
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod  # before exec, as dataclasses look their module up
        spec.loader.exec_module(mod)
    return sys.modules[name]


def clean_stale_dirs(root: str | Path | None = None) -> list[Path]:
    """Remove the temporary folders of add-on processes that are gone (Blender was killed,
    so neither it nor its child could clean up); return them. Only folders named by
    ``OPERATOR_PREFIX``/``JOB_PREFIX`` with a dead pid, and on POSIX owned by this user."""
    pid_alive = _watchdog().pid_alive

    root = Path(root or tempfile.gettempdir())
    removed = []
    try:
        entries = list(root.iterdir())
    except OSError:
        return removed
    for path in entries:
        m = _OWNED.match(path.name)
        if not m or int(m.group(1)) == os.getpid() or pid_alive(int(m.group(1))):
            continue
        try:
            if not path.is_dir() or path.is_symlink() or (
                    os.name == "posix" and path.stat().st_uid != os.getuid()):
                continue
        except OSError:
            continue
        shutil.rmtree(path, ignore_errors=True)
        removed.append(path)
    return removed


#: what each stage of the child does, in the user's words, in the order they run
STAGES = {"starting": "Starting the solver", "meshing": "Meshing the domain",
          "topology": "Computing the topology", "naming": "Naming the loops",
          "bundle": "Building the bundle", "assembly": "Assembling the Laplacian",
          "spectrum": "Solving for eigenfunctions", "surface": "Extracting the zero surface",
          "nodal": "Extracting the nodal curves", "cut": "Computing the harmonic cut",
          "done": "Done"}


def stage_text(stage: str, fraction: float, stage_seconds: float) -> str:
    """One line for the status bar and the panel: the stage in words with its real fraction
    where the child reports one (shown only as 1 % to 99 %: never "0 %", never "100 %" of a
    stage still running), else the seconds it has been running."""
    words = STAGES.get(stage, stage.capitalize())
    if 0.0 < fraction < 1.0 and 1 <= round(100 * fraction) <= 99:
        return f"{words}: {round(100 * fraction)}%"
    if stage == "done":
        return words
    return f"{words}… {stage_seconds:.0f} s"


def overall_fraction(stage: str, fraction: float) -> float:
    """The progress bar's position: the stage's place among :data:`STAGES` (the steps that
    are done), plus its own fraction of one step where it reports one."""
    names = list(STAGES)
    if stage not in names:
        return 0.0
    i = names.index(stage)
    own = fraction if 0.0 < fraction < 1.0 else 0.0
    return min(1.0, (i + own) / (len(names) - 1))


def child_environment(extra_paths: Iterable[str] = (), tmpdir: Path | None = None
                      ) -> dict[str, str]:
    """Environment for the child: PYTHONPATH = package parent + site-packages dirs we see;
    with ``tmpdir`` its temporary files (fTetWild's folder, ...) go there (``TMPDIR``,
    ``TEMP``, ``TMP``), so whoever removes the job's folder removes them too."""
    paths = [str(PACKAGE_DIR.parent), *extra_paths]
    paths += [p for p in sys.path if p and ("site-packages" in p or "dist-packages" in p)]
    seen: list[str] = []
    for p in paths:
        if p not in seen and os.path.isdir(p):
            seen.append(p)
    env = dict(os.environ)
    old = env.get("PYTHONPATH")
    env["PYTHONPATH"] = os.pathsep.join(seen + ([old] if old else []))
    env.setdefault("PYTHONUNBUFFERED", "1")
    env["FLATBUNDLE_PARENT_PID"] = str(os.getpid())  # the child ends with this process
    if tmpdir is not None:
        Path(tmpdir).mkdir(parents=True, exist_ok=True)
        for name in ("TMPDIR", "TEMP", "TMP"):
            env[name] = str(tmpdir)
    return env


_BOOT = """\
import importlib.util, sys
root = sys.argv[1]
spec = importlib.util.spec_from_file_location(
    "flatbundle", root + "/__init__.py", submodule_search_locations=[root])
mod = importlib.util.module_from_spec(spec)
sys.modules["flatbundle"] = mod
spec.loader.exec_module(mod)
from flatbundle.core.app.child import main
sys.exit(main(sys.argv[2:]))
"""


@dataclass(kw_only=True)
class _Child:
    """What both runners share: the child process in its own temporary directory and process
    group, its progress file, and the state of the job it is running (``stage``,
    ``fraction``, ``error``: a one-sentence message or ``None``, ``done``, ``cancelled``)."""

    extra_paths: tuple[str, ...] = ()
    python: str = field(default_factory=lambda: sys.executable)
    workdir: Path | None = None
    process: subprocess.Popen | None = None
    stage: str = "starting"
    fraction: float = 0.0
    #: ``time.monotonic()`` when the current stage began (for the elapsed seconds)
    stage_since: float = field(default_factory=time.monotonic)
    error: str | None = None
    done: bool = False
    cancelled: bool = False
    _read_pos: int = field(default=0, repr=False)

    @property
    def command(self) -> list[str]:
        """The child's command line: it imports the package from ``PACKAGE_DIR`` under the
        name ``flatbundle`` whatever the folder is called (``bl_ext.<repo>.flatbundle`` in
        Blender, any clone name in development), then runs ``flatbundle.core.app.child``."""
        return [self.python, "-c", _BOOT, str(PACKAGE_DIR)]

    @property
    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def _new_workdir(self) -> Path:
        """A fresh temporary directory for the next child (the previous one is removed, and
        those of add-on processes that were killed)."""
        self._remove_workdir()
        clean_stale_dirs()
        self.workdir = Path(tempfile.mkdtemp(prefix=JOB_PREFIX))
        self._read_pos = 0
        return self.workdir

    def _launch(self, *args: str, stdin=subprocess.DEVNULL) -> None:
        """Start the child in ``self.workdir``: stdout to progress.jsonl, stderr to stderr.txt."""
        out = open(self.workdir / "progress.jsonl", "wb")  # noqa: SIM115 (child owns it)
        err = open(self.workdir / "stderr.txt", "wb")  # noqa: SIM115
        try:
            self.process = subprocess.Popen(
                [*self.command, *args],
                cwd=self.workdir, env=child_environment(self.extra_paths,
                                                        tmpdir=self.workdir / "tmp"),
                stdin=stdin, stdout=out, stderr=err,
                start_new_session=(os.name == "posix"),
                creationflags=getattr(subprocess, "CREATE_NEW_PROCESS_GROUP", 0),
            )
        finally:
            out.close()
            err.close()

    def _messages(self) -> list[dict]:
        """The complete progress lines written since the last call."""
        with open(self.workdir / "progress.jsonl", "rb") as fh:
            fh.seek(self._read_pos)
            chunk = fh.read()
        end = chunk.rfind(b"\n")
        if end < 0:
            return []
        self._read_pos += end + 1
        out = []
        for line in chunk[: end + 1].splitlines():
            try:
                msg = json.loads(line)
            except ValueError:
                continue
            if isinstance(msg, dict):
                out.append(msg)
        return out

    @property
    def stage_seconds(self) -> float:
        return time.monotonic() - self.stage_since

    def progress_text(self) -> str:
        return stage_text(self.stage, self.fraction, self.stage_seconds)

    def _apply(self, msg: dict) -> None:
        if "stage" in msg:
            if str(msg["stage"]) != self.stage:
                self.stage_since = time.monotonic()
            self.stage = str(msg["stage"])
            self.fraction = float(msg.get("fraction", self.fraction))
        if msg.get("error"):
            self.error = job_error_text(msg)

    def _stderr_sentence(self, code: int) -> str:
        if code < 0 and os.name == "posix":
            return f"The solver process was killed (signal {-code})."
        text = (self.workdir / "stderr.txt").read_text(errors="replace").strip().splitlines()
        last = text[-1] if text else f"exit code {code}"
        return f"The solver process failed: {last}"

    def poll(self) -> bool:
        raise NotImplementedError

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the job ends (scripts and tests); return ``done``."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.process is not None and not self.poll():
            if deadline is not None and time.monotonic() >= deadline:
                return False
            time.sleep(0.02)
        return self.done

    def _kill(self) -> None:
        """Stop the child (its whole process group) and reap it: no process is left behind."""
        proc = self.process
        if proc is not None and proc.poll() is None:
            try:
                if os.name == "posix":
                    os.killpg(proc.pid, signal.SIGTERM)
                else:
                    proc.terminate()
                proc.wait(3.0)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                pass
            if proc.poll() is None:
                try:
                    if os.name == "posix":
                        os.killpg(proc.pid, signal.SIGKILL)
                    else:
                        proc.kill()
                except ProcessLookupError:
                    pass
                proc.wait(5.0)
        if proc is not None and proc.stdin is not None:
            try:
                proc.stdin.close()
            except OSError:
                pass

    def _load_result(self, out: Path) -> tuple[dict, dict[str, np.ndarray]]:
        summary = json.loads((out / "result.json").read_text())
        npz = out / "result.npz"
        arrays: dict[str, np.ndarray] = {}
        if npz.exists():
            with np.load(npz) as data:
                arrays = {k: data[k] for k in data.files}
        return summary, arrays

    def _remove_workdir(self) -> None:
        if self.workdir is not None:
            shutil.rmtree(self.workdir, ignore_errors=True)


@dataclass
class JobRunner(_Child):
    """One child-process job: :meth:`start`, then :meth:`poll` until ``done``; :meth:`cancel`.

    ``stage``/``fraction`` follow the child's progress lines; after the child ends, ``error`` holds
    its one-sentence message (or ``None``), and :meth:`result` returns ``(summary, arrays)``.
    """

    spec: dict

    def start(self) -> JobRunner:
        """Write the spec into a fresh temporary directory and launch the child."""
        workdir = self._new_workdir()
        spec_path = workdir / "spec.json"
        spec_path.write_text(json.dumps(self.spec))
        self._launch(str(spec_path), str(workdir))
        return self

    def poll(self) -> bool:
        """Read new progress; return True once the child has ended (``done``)."""
        if self.done or self.process is None:
            return self.done
        code = self.process.poll()
        for msg in self._messages():  # after poll(): every line of an ended child is read
            self._apply(msg)
        if code is None:
            return False
        self.done = True
        if code != 0 and not self.cancelled and self.error is None:
            self.error = self._stderr_sentence(code)
        elif code == 0 and not (self.workdir / "result.json").exists():
            self.error = "The solver process ended without writing a result."
        return True

    def cancel(self) -> None:
        """Stop the child (its whole process group) and reap it: no process is left behind."""
        self.cancelled = True
        self._kill()
        self.done = True

    def result(self) -> tuple[dict, dict[str, np.ndarray]]:
        """The child's summary (result.json) and arrays (result.npz) after success."""
        return self._load_result(self.workdir)

    def cleanup(self) -> None:
        """Cancel if still running and delete the working directory."""
        if self.running:
            self.cancel()
        self._remove_workdir()


@dataclass(kw_only=True)
class JobServer(_Child):
    """The persistent child (``child --serve``): :meth:`submit` a spec, :meth:`poll` until
    ``done``, read :meth:`result`; the next submit reuses the child and its solved Pipelines.

    One request runs at a time; ``stage``, ``fraction``, ``error``, ``done`` and ``cancelled``
    describe the current one (``current``, its id). :meth:`cancel` kills the child (a running
    request cannot be interrupted otherwise; the next submit starts a new one), :meth:`stop`
    ends it for good (quit, then kill) and removes its directory.
    """

    current: str | None = None
    _count: int = field(default=0, repr=False)

    def start(self) -> JobServer:
        """Launch the child unless it is running (in a fresh temporary directory)."""
        if not self.running:
            self._kill()  # reap a child that died, close its pipe
            self._launch("--serve", str(self._new_workdir()), stdin=subprocess.PIPE)
            self.current = None
        return self

    def _send(self, obj: dict) -> None:
        self.process.stdin.write((json.dumps(obj) + "\n").encode())
        self.process.stdin.flush()

    def submit(self, spec: dict) -> str:
        """Send one job to the child (started if needed); return its request id."""
        if self.current is not None and not self.poll():
            raise RuntimeError("The solver is still running a job.")
        self.start()
        if self.current is not None:  # the previous result has been read or abandoned
            shutil.rmtree(self.workdir / self.current, ignore_errors=True)
        self._count += 1
        rid = f"r{self._count}"
        try:
            self._send({"id": rid, "spec": spec})
        except OSError:  # the child died since the last look: once more with a new one
            self._kill()
            self.start()
            self._send({"id": rid, "spec": spec})
        self.current, self.stage, self.fraction = rid, "starting", 0.0
        self.stage_since = time.monotonic()
        self.error, self.done, self.cancelled = None, False, False
        return rid

    def poll(self) -> bool:
        """Read new progress of the current request; return True once it has ended."""
        if self.current is None or self.done:
            return True
        code = self.process.poll()
        for msg in self._messages():
            if msg.get("id") != self.current:
                continue
            self._apply(msg)
            if msg.get("done") or msg.get("error"):
                self.done = True
        if not self.done and code is not None:  # the child ended in the middle of the job
            self.done = True
            self.error = self._stderr_sentence(code)
        return self.done

    def result(self, rid: str | None = None) -> tuple[dict, dict[str, np.ndarray]]:
        """Summary and arrays of a finished request (default: the current one)."""
        return self._load_result(self.workdir / (rid or self.current))

    def cancel(self) -> None:
        """Kill the child and drop what it was doing (nothing of the request survives)."""
        self._kill()
        self._remove_workdir()
        self.cancelled = self.done = True
        self.error = None

    def stop(self, timeout: float = 2.0) -> None:
        """End the child: ask it to quit, kill it if it does not within ``timeout`` seconds
        (at once if it is running a job: it would read the quit only after the job), and
        remove its directory."""
        proc = self.process
        if proc is not None and proc.poll() is None and self.poll():
            try:
                self._send({"quit": True})
                proc.stdin.close()
                proc.wait(timeout)
            except (OSError, subprocess.TimeoutExpired):
                pass
        self._kill()
        self._remove_workdir()
        if self.current is not None and not self.done:
            self.cancelled = self.done = True

    cleanup = stop
