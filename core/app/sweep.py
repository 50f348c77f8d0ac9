"""``flatbundle sweep``: a family of characters from the trivial to the twisted bundle.

One free generator's phase θ runs over a range (``--phase-range 0,0.5 --steps n``, the others
fixed); at each step the lowest eigenpairs of the character's Laplacian are solved on the same
mesh and topology (one :class:`.pipeline.Pipeline`) and the zero set of the chosen eigenfunction
is measured: nodal curves for a complex bundle, the zero surface where the bundle is real
(θ = ½ on a knot complement: the spanning surface appears). Optionally each step's zero set is
written to a folder and λ(θ) is plotted (matplotlib, a dev extra; the add-on never needs it).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..progress import Progress
from ..stages.bundle.bundle import BundleError
from .pipeline import Pipeline
from .query import settled_k


def phase_sweep(pipe: Pipeline, lo: float = 0.0, hi: float = 0.5, steps: int = 11,
                generator: int = 0, base: list[float] | None = None,
                torsion: list[int] | None = None, order: int = 1, k: int = 4, eigen: int = 0,
                out_dir: Path | None = None, progress: Progress | None = None) -> dict:
    """λ(θ) and the zero set of eigenfunction ``eigen`` for θ in linspace(lo, hi, steps) on
    free generator ``generator`` (the other phases from ``base``, default 0). JSON-ready."""
    r = int(pipe.topology.h1_rank)
    if r == 0:
        raise ValueError("H_1 has no free part here, so there is no phase to sweep (use "
                         "--roots for the torsion characters)")
    if not 0 <= generator < r:
        raise ValueError(f"--generator {generator} is out of range: H_1 has {r} free "
                         "generator(s)")
    if steps < 1:
        raise ValueError("--steps must be at least 1")
    base = [0.0] * r if base is None or not len(base) else [float(x) for x in base]
    if len(base) != r:
        raise ValueError(f"--phases needs {r} entries (one per free generator), got {len(base)}")
    thetas = np.linspace(float(lo), float(hi), int(steps))
    rows: list[dict[str, Any]] = []
    for i, th in enumerate(thetas):  # one solve per step
        if progress:
            progress("sweep", i / len(thetas))
        free = list(base)
        free[generator] = float(th)
        row: dict[str, Any] = {"phase": float(th)}
        try:
            res = pipe.character_section(free, torsion, order, k, eigen)
        except BundleError as exc:  # the trivial bundle's constant: no zero set, still λ
            spec = pipe.character_spectrum(free, torsion, order, settled_k(k, eigen))
            row.update(eigenvalues=[float(x) for x in spec.eigenvalues], section="trivial",
                       multiplicity=1, note=str(exc))
        else:
            row.update(eigenvalues=[float(x) for x in res.spectrum.eigenvalues],
                       multiplicity=res.multiplicity)
            if res.surface is not None:
                top = res.surface.topology()
                row.update(section="real", surface_area=top["area"],
                           euler_characteristic=top["euler_characteristic"],
                           boundary_loops=top["boundary_loops"],
                           orientable=top["orientable"])
            else:
                row.update(section="complex", **res.curves.summary())
            if out_dir is not None:
                row["file"] = str(_write_step(Path(out_dir), i, res))
        pipe.forget_character(free, torsion)
        rows.append(row)
    if progress:
        progress("sweep", 1.0)

    def col(key: str, default: Any = None) -> list:
        return [row.get(key, default) for row in rows]

    loops = pipe.phase_loops
    return {"phases": thetas.tolist(), "generator": int(generator),
            "phase_loop": loops[generator] if loops else None, "base_phases": base,
            "roots": [int(x) for x in (torsion or [])], "order": int(order), "eigen": int(eigen),
            "lambda0": [row["eigenvalues"][0] for row in rows],
            "eigenvalue": [row["eigenvalues"][eigen] for row in rows],
            "eigenvalues": col("eigenvalues"), "multiplicity": col("multiplicity"),
            "section": col("section"), "nodal_length": col("nodal_length"),
            "nodal_loops": col("nodal_loops"), "nodal_arcs": col("nodal_arcs"),
            "surface_area": col("surface_area"), "files": col("file"), "steps": rows}


def _write_step(out: Path, i: int, res: Any) -> Path:
    from ..mesh.surface_io import write_curves, write_surface

    out.mkdir(parents=True, exist_ok=True)
    if res.surface is not None:
        return write_surface(out / f"step{i:03d}_surface.ply", res.surface)
    v, pieces, closed = res.curves.polylines()
    return write_curves(out / f"step{i:03d}_nodal.obj", v, pieces, closed)


def plot_sweep(result: dict, path: str | Path, analytic: tuple[np.ndarray, np.ndarray] | None
               = None, title: str = "") -> Path:
    """A PNG of λ(θ) (and the nodal length or surface area on a second axis); ``analytic``:
    (θ, λ) of a closed form drawn as a line. Needs matplotlib (dev extra)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise RuntimeError("--plot needs matplotlib (pip install matplotlib)") from exc
    th = np.asarray(result["phases"])
    lam = np.asarray(result["eigenvalue"], dtype=float)
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    ax.plot(th, lam, "o", color="C0", label=f"λ{result['eigen']}(θ), P{result['order']} FEM")
    if analytic is not None:
        ax.plot(analytic[0], analytic[1], "-", color="C1", lw=1.2, label="closed form")
    ax.set_xlabel("θ (turns)" + (f", holonomy e^{{2πiθ}} around {result['phase_loop']}"
                                 if result.get("phase_loop") else ""))
    ax.set_ylabel("eigenvalue")
    length = np.array([np.nan if x is None else x for x in result["nodal_length"]], float)
    if np.nanmax(length, initial=0.0) > 0:
        ax2 = ax.twinx()
        ax2.plot(th, length, "s--", color="C2", ms=4, label="nodal length")
        ax2.set_ylabel("nodal length", color="C2")
        ax2.tick_params(axis="y", colors="C2")
        ax2.set_ylim(bottom=0)
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = ax2.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, loc="upper left", fontsize=8)
    else:
        if np.isfinite(length).any():
            ax.plot([], [], " ", label="no nodal curves at any complex step")
        ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
