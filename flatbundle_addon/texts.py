"""Every sentence the add-on shows (panel labels, status line, reports, tooltips), made from
structured values: H_1 from its rank and torsion orders, the spectrum, the zero surface's and
the nodal curves' topology, the job's errors. No ``bpy``: the values are handed in.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

CANCELLED = "Cancelled: nothing was added."
RUNNING = "A Flat Bundle job is already running (press Esc to cancel it)"


def h1_text(rank: int, torsion: Sequence[int]) -> str:
    """H_1 as a sum a Blender user can read: rank copies of Z (Z^rank past 4), then one Z_t
    per torsion order t: 'Z + Z + Z2', 'Z5 + Z5', '0'."""
    parts = ["Z"] * rank if rank <= 4 else [f"Z^{rank}"]
    parts += [f"Z{int(t)}" for t in torsion]
    return " + ".join(parts) or "0"


def h1_line(rank: int, torsion: Sequence[int], tets: int) -> str:
    """The analysis box's first line: H_1 and the mesh size."""
    return f"H1 = {h1_text(rank, torsion)}   ({tets} tetrahedra)"


def analysis_status(rank: int, torsion: Sequence[int], loops: int) -> str:
    """The status after Analyze: H_1 and how many loops a bundle can flip around."""
    return (f"H1 = {h1_text(rank, torsion)}: "
            + (f"{loops} loop{'s' if loops != 1 else ''} to flip the sign around." if loops
               else "no loop to flip around, only the trivial bundle."))


def mesher_text(mesh: dict) -> str:
    """Which mesher made the mesh and why ('gmsh: ...', the core's reason in the panel's
    words: :func:`panel_words`), or '' when the summary says none."""
    if not mesh.get("mesher"):
        return ""
    return panel_words(f"{mesh['mesher']}: {mesh.get('mesher_reason', '')}".rstrip(": "))


def eigenvalue_label(index: int, value: float, chosen: int) -> str:
    """One entry of the eigenvalue list; the chosen one is marked '<'."""
    return f"{index}: {value:.5g}" + (" <" if index == chosen else "")


def near_lines(near: int, chosen: int) -> list[str]:
    """The warning that the chosen eigenvalue and eigenvalue ``near`` are nearly equal."""
    return [f"Eigenvalues {min(near, chosen)} and {max(near, chosen)} are nearly equal:",
            "where the surface lands is arbitrary between them"]


def nodal_text(loops: int, arcs: int, length: float) -> str:
    """The nodal curves of a complex section: closed loops, arcs on the boundary, length."""
    return f"{loops} loop(s), {arcs} arc(s), length {length:.4g}"


def surface_lines(euler: int, boundary: int, orientable: bool, genus: int,
                  components: int) -> list[str]:
    """The zero surface's topology: χ and boundary loops, then orientability with the genus
    (orientable) or crosscap number (non-orientable) and the components."""
    kind = "genus" if orientable else "crosscaps (non-orientable genus)"
    return [f"Euler characteristic {euler}, {boundary} boundary loop(s)",
            f"{'Orientable' if orientable else 'Non-orientable'}, {kind} {genus}, "
            f"{components} component(s)"]


def _sentence(note: Any) -> str:
    note = str(note)
    return note[:1].upper() + note[1:] + "."


def compute_notes(summary: dict, made: Sequence[str]) -> list[str]:
    """The sentences after the result: the harmonic cut's and the cocycle's topology (when
    they were added), the core's notes (why the cut was skipped, ...) and the eigenvalue note
    in the panel's words (:func:`panel_words`)."""
    notes = []
    if "cut" in made:
        cut = summary.get("cut") or {}
        notes.append(f"Harmonic cut: Euler characteristic "
                     f"{cut.get('euler_characteristic', '?')}, "
                     f"{cut.get('boundary_loops', '?')} boundary loop(s).")
    if "cocycle" in made:
        coc = summary.get("cocycle") or {}
        notes.append(f"Cocycle: {coc.get('triangles', '?')} triangles, Euler characteristic "
                     f"{coc.get('euler_characteristic', '?')}.")
    notes += [panel_words(str(n)) for n in summary.get("notes") or []]
    if summary.get("eigenvalue_note"):
        notes.append(_sentence(panel_words(str(summary["eigenvalue_note"]))))
    return notes


def compute_status(summary: dict, made: Sequence[str]) -> str:
    """The status after Compute: the nodal curves (complex section) or the zero surface's
    topology with the near-crossings resolved, or that nothing was added; then the notes."""
    surf = summary.get("surface") or {}
    if summary.get("section", "real") == "complex":
        nodal = summary.get("nodal") or {}
        phases = ", ".join(f"{x:.3g}" for x in (summary.get("character") or {}).get("phases", []))
        msg = (f"Nodal curves (phase {phases}): "
               + nodal_text(int(nodal.get("nodal_loops", 0)), int(nodal.get("nodal_arcs", 0)),
                            float(nodal.get("nodal_length", 0.0))) + "."
               if "curves" in made else f"Phase {phases}: the eigenfunction has no zeros "
               "(no nodal curves; nothing was added).")
    elif "surface" not in made:
        msg = "The eigenfunction has no zero surface for this class (nothing was added)."
    else:
        msg = (f"Surface: Euler characteristic {int(surf.get('euler_characteristic', 0))}, "
               f"{int(surf.get('boundary_loops', 0))} boundary loop(s), "
               f"{'orientable' if surf.get('orientable', False) else 'non-orientable'}.")
        crossed = surf.get("crossings") or {}
        if crossed.get("regions_resolved"):
            raw = crossed.get("raw") or {}
            msg += (f" {crossed['regions_resolved']} near-crossing(s) resolved (the plain zero "
                    f"set: Euler characteristic {raw.get('euler_characteristic', '?')}).")
    return " ".join([msg, *compute_notes(summary, made)])


#: the core's command-line options and the panel control that sets the same value (its label
#: as the panel shows it); a class chosen by ``--flip`` or ``--holonomy`` is the Flip toggles
CONTROLS = {"k": "Eigenfunctions", "eigen": "Surface from eigenfunction", "domain": "Domain",
            "resolution": "Resolution", "crossings": "Resolve Crossings",
            "tube-radius": "Tube Radius", "phi": "Cut Level", "phases": "U(1) Phases",
            "order": "Accuracy", "flip": "Flip", "holonomy": "Flip"}
_OPTION = re.compile(r"--([a-z][a-z0-9-]*)")
_FLIPS = re.compile(r"--flip\s*/\s*--holonomy|--holonomy\s*/\s*--flip")


def panel_words(message: str) -> str:
    """``message`` with every command-line option named as the panel names it: an option with
    a control (:data:`CONTROLS`) becomes that control's label in quotes ('raise --k' ->
    'raise "Eigenfunctions"'), any other becomes 'the <option>' ('--solver x' -> 'the solver
    x'); the value after ``--crossings`` goes (the control is a toggle)."""
    message = _FLIPS.sub("--flip", message)
    message = re.sub(r"--crossings (resolve|raw)\b", "--crossings", message)

    def name(m: re.Match) -> str:
        option = m.group(1)
        return f'"{CONTROLS[option]}"' if option in CONTROLS else f"the {option}"

    return _OPTION.sub(name, message)


#: the settings the core's errors name (``$field``, :data:`..core.errors.FIELDS`) as the panel
#: names them: its controls' labels, in quotes
PANEL_NAMES = {field: f'"{label}"' for field, label in CONTROLS.items()}


def job_error_text(msg: dict) -> str:
    """The job's error line (``{"error", "template", ...}``, :func:`..core.app.job
    .error_message`) as one sentence in the panel's words: the template's settings named by
    their controls (:data:`PANEL_NAMES`), else the sentence with its options renamed
    (:func:`panel_words`)."""
    from ..core.errors import worded

    template = msg.get("template")
    text = worded(str(template), PANEL_NAMES) if template else str(msg.get("error") or "")
    text = panel_words(text.replace('"Flip" / "Flip"', '"Flip"').strip().rstrip("."))
    return text[:1].upper() + text[1:] + "."


def error_text(exc: BaseException, starting: bool = False) -> str:
    """One sentence for the user from an exception of the job (or of starting its child),
    in the panel's words (:func:`job_error_text`)."""
    from ..core.app.job import JobError, error_message
    from ..core.errors import Phrased
    from .spec import SourceError

    if isinstance(exc, SourceError):
        return panel_words(str(exc))
    if isinstance(exc, JobError | Phrased):
        return job_error_text(error_message(exc))
    if isinstance(exc, ImportError):
        return f"The flatbundle core is incomplete here ({exc})."
    if isinstance(exc, MemoryError):
        return "Out of memory: choose a coarser resolution or linear accuracy."
    if starting and isinstance(exc, OSError | RuntimeError):
        return f"The solver process could not start ({exc})."
    return f"Internal error ({type(exc).__name__}: {exc})."


def status_bar(action: str, text: str) -> str:
    """The status bar while a job runs: the action, what it does now, how to cancel."""
    return f"Flat Bundle {action}: {text} (Esc to cancel)"


def megabytes(n: int) -> str:
    return f"{n / 2**20:.1f} MB"


def cache_description(stats: dict) -> str:
    """The Clear Mesh Cache button's tooltip from :func:`..core.meshing.cache.cache_stats`."""
    return (f"Remove the {stats['entries']} cached tetrahedral meshes "
            f"({megabytes(stats['bytes'])}, kept in {stats['folder']}, at most "
            f"{megabytes(stats['limit_bytes'])}); the next run of each domain meshes it again")


def cache_cleared(done: dict) -> str:
    """The report after clearing the cache (:func:`..core.meshing.cache.clear_cache`)."""
    return (f"Removed {done['removed']} cached meshes ({megabytes(done['bytes'])}) from "
            f"{done['folder']}.")
