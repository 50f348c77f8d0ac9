"""Every paper figure the project can make, from one command: PNGs, a contact sheet and a table.

    .venv/bin/python scripts/figures.py --out figures [--quick] [--only fig5 fig11-isometry]
                                        [--list] [--size 1280] [--samples 64]
                                        [--study-json rows.json]

Renders go through ``scripts/trefoil_seifert.py`` (one process each: the preset, its class
``--flip``, ``--eigen``, ``--cut --phi``, camera); plots through ``core/app/plots.py``. ``--quick``
uses the coarse meshes, 480 px and 8 samples (minutes on a laptop); the default is the default
meshes at 1280×960 with 64 samples. ``--only`` keeps the figures whose name starts with one of
the given prefixes (a full name selects that figure only). Writes ``OUT/<figure>.png`` for
each, ``OUT/contact_sheet.png`` (when more than one figure was made) and ``OUT/figures.md``, the
table of what each figure shows (preset, class, χ, orientability, boundary loops, λ), which
is also printed.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RENDER = REPO / "scripts" / "trefoil_seifert.py"
SIDE = ["--azimuth", "20", "--elevation", "50"]  # down into a solid's holes
SIDE9 = ["--azimuth", "40", "--elevation", "45"]  # the double torus' surface and cut walls

# name -> (paper figure, preset, extra render arguments, caption)
RENDERS: dict[str, tuple[str, str, list[str], str]] = {
    "fig4-unknot": ("Fig. 4 top", "unknot", [], "unknot in a roomy box: the inner membrane"),
    "fig4-unknot-outer": ("Fig. 4 top", "unknot-outer", [],
                          "unknot in a tight box: the outer membrane"),
    "fig4-trefoil": ("Fig. 4 bottom", "trefoil-elongated", [],
                     "elongated trefoil: its Seifert surface"),
    "fig5-hopf-A": ("Fig. 5", "hopf-link", ["--flip", "A"], "Hopf link, flip around A"),
    "fig5-hopf-cocycle": ("Fig. 5", "hopf-link", ["--flip", "A", "--cocycle"],
                          "Hopf link, flip around A, with the dual one-form: the triangles on "
                          "which the cocycle is 1 (violet)"),
    "fig5-hopf-B": ("Fig. 5", "hopf-link", ["--flip", "B"], "Hopf link, flip around B"),
    "fig5-hopf-AB": ("Fig. 5", "hopf-link", ["--flip", "A", "B"],
                     "Hopf link, flip around A and B"),
    "fig6-whitehead": ("Fig. 6", "whitehead-link", [], "Whitehead link, flip around A"),
    "fig6-borromean": ("Fig. 6", "borromean-rings", [], "Borromean rings, flip around A"),
    "fig6-figure-eight": ("Fig. 6", "figure-eight", [], "figure-eight knot"),
    "fig6-cinquefoil": ("Fig. 6", "cinquefoil", [], "cinquefoil T(2,5)"),
    "fig6-knot-5-2": ("Fig. 6", "knot-5-2", [], "three-twist knot 5_2"),
    "fig6-torus-link-2-4": ("Fig. 6", "torus-link-2-4", [], "torus link T(2,4), flip around A"),
    "fig7-solid-torus": ("Fig. 7", "solid-torus", SIDE, "solid torus: the meridian disk"),
    "fig7-solid-torus-complement": ("Fig. 7", "solid-torus-complement", [],
                                    "complement of a solid torus in a box"),
    "fig8-noise": ("Fig. 8", "solid-torus-noisy", SIDE,
                   "solid torus with 25 % surface noise (compare fig7-solid-torus)"),
    "fig10-torus3-unknot": ("Fig. 10 right", "torus3-unknot", [],
                            "3-torus minus a voxel unknot: the flat membrane"),
}
PHIS = {"quick": (0.25, 0.5), "full": (0.1, 0.3, 0.5, 0.7, 0.9)}
PLOTS = {"fig8-noise-study": ("Fig. 8", "solid torus with surface noise: λ0 and the zero "
                              "surface's area relative to no noise, against the noise"),
         "fig10-unknot-box": ("Fig. 10 left", "box minus an off-centre unknot (z = 0.8, "
                              "near the lid): the membrane bows toward the lid, a cap above "
                              "z = 0.8 (front half of the tube cut away)"),
         "fig10-unknot-torus3": ("Fig. 10 middle", "T³ minus the same off-centre unknot: the "
                                 "membrane stays the flat disc z = 0.8 (front half of the tube "
                                 "cut away)"),
         "fig8-resolution-study": ("§9 resolution", "χ, λ0 and the zero surface's area against "
                                   "the tet count per preset and class (rows of "
                                   "--study-json, else the study recorded in "
                                   "benchmarks/results/; --quick: a tiny study of two "
                                   "presets, coarse and preview)"),
         "fig11-isometry": ("Fig. 11", "spectra of T³ minus an object at two isometric "
                            "positions, P1 and P2, and their relative difference"),
         "fig11-convergence": ("§10.4", "relative error of λ1 = 4π² of T³ under refinement, "
                               "P1 and P2, log-log with the fitted order"),
         "fig12-seifert-weber": ("Fig. 12", "Seifert-Weber space minus a smooth solid torus "
                                 "(level-set carving, grey): its spanning disc (red) in the "
                                 "Poincaré ball (numpy rasterizer)")}


def catalogue(quick: bool) -> dict[str, tuple[str, str, list[str], str]]:
    figs = dict(RENDERS)
    for phi in PHIS["quick" if quick else "full"]:
        figs[f"fig9-double-torus-phi{phi:g}"] = (
            "Fig. 9", "double-torus-cube", ["--cut", "--phi", str(phi), *SIDE9],
            f"double torus: zero surface (orange, blue its back) and harmonic cut at φ = "
            f"{phi:g} (green); the solid translucent, its edges dark")
    return figs


def run_render(name: str, preset: str, extra: list[str], out: Path, args) -> dict:
    cmd = [sys.executable, str(RENDER), "--preset", preset, "--name", name, "--out", str(out),
           "--resolution", args.resolution, "--size", str(args.size),
           "--samples", str(args.samples), *extra]
    env = {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"{name}: render failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    rep = json.loads(lines[-1])
    (out / f"{name}.blend").unlink(missing_ok=True)  # the figure is the PNG
    return rep


def plot_noise_study(out: Path, quick: bool) -> dict:
    from flatbundle.core.app.pipeline import Pipeline
    from flatbundle.core.app.plots import study_plot
    from flatbundle.core.app.presets import load_preset, noisy_solid_tube, preset_curves
    from flatbundle.core.meshing.resolution import Resolution

    d = load_preset("solid-torus-noisy").domain
    noises = (0.0, 0.1, 0.25, 0.4) if quick else (0.0, 0.05, 0.1, 0.15, 0.25, 0.35, 0.45)
    lam, area, chi = [], [], set()
    for noise in noises:
        dom = noisy_solid_tube(preset_curves(d), float(d["tube_radius"]),
                               int(d.get("segments", 12)), noise, int(d.get("noise_seed", 0)),
                               resolution=Resolution.parse("coarse" if quick else "default"),
                               name=f"solid-torus-noise{noise:g}")
        res = Pipeline(dom).run(flip=["core-1"], k=2)
        topo = res.surface.topology()
        lam.append(float(res.eigenvalues[0]))
        area.append(float(topo["area"]))
        chi.add(int(topo["euler_characteristic"]))
    study_plot([100 * x for x in noises],
               {r"$\lambda_0$ / $\lambda_0$(no noise)": [v / lam[0] for v in lam],
                "zero surface area / area (no noise)": [a / area[0] for a in area]},
               out, xlabel="surface noise (% of the tube radius)", ylabel="ratio to no noise",
               title=f"solid torus, flip around the core: χ = {sorted(chi)} at every noise")
    return {"class": ["core-1"], "euler_characteristic": ",".join(map(str, sorted(chi))),
            "eigenvalue": lam[noises.index(0.25)] if 0.25 in noises else lam[-1]}


STUDY_JSON: Path | None = None  # --study-json: rows of benchmarks/bench_resolution_study.py
#: the study recorded in the repository (every class of the link and knot presets; P1, P2 and
#: adaptive): the full run's figure, when no --study-json is given
RECORDED_STUDY = Path(__file__).resolve().parent.parent / "benchmarks/results/resolution_study.json"


def resolution_rows(presets: tuple[str, ...] = ("unknot", "solid-torus"),
                    resolutions: tuple[str, ...] = ("coarse", "preview"), order: int = 1
                    ) -> list[dict]:
    """A tiny resolution study (:func:`flatbundle.core.app.study.study_rows`: every class of
    each preset at each resolution), rows with the keys of
    :data:`flatbundle.core.app.plots.RESOLUTION_KEYS`."""
    from flatbundle.core.app.study import study_rows

    return study_rows(presets, levels=resolutions, orders=(order,))


def plot_resolution_study(out: Path, quick: bool) -> dict:
    from flatbundle.core.app.plots import resolution_plot

    study = STUDY_JSON
    if study is None and not quick and RECORDED_STUDY.is_file():
        study = RECORDED_STUDY  # the whole study, as benchmarks/bench_resolution_study.py made it
    rows = json.loads(study.read_text()) if study is not None else resolution_rows()
    if isinstance(rows, dict):  # {"rows": [...]} as well as a bare list
        rows = rows.get("rows", [])
    resolution_plot(rows, out)
    return {"class": "per preset", "euler_characteristic": ",".join(
        sorted({str(r["euler_characteristic"]) for r in rows})), "eigenvalue": None}


def plot_isometry(out: Path, quick: bool) -> dict:
    sys.path.insert(0, str(REPO / "scripts"))
    import isometry_invariance as iso

    from flatbundle.core.manifolds.platycosms import torus3_minus_cells
    from flatbundle.core.stages.spectrum.spectrum import compute_spectrum

    n, k = (6, 20) if quick else (12, 40)
    block = max(1, n // 6)
    meshes = [torus3_minus_cells(n, iso.object_cells(block, False, (2, 2, 3))),
              torus3_minus_cells(n, iso.object_cells(block, True, (5, 4, 1)))]
    spec = {(o, p): compute_spectrum(m, order=o, k=k).eigenvalues
            for o in (1, 2) for p, m in enumerate(meshes, 1)}
    iso.plot(spec, out)
    return {"class": "trivial", "eigenvalue": float(sorted(spec[2, 1])[1])}


def plot_convergence(out: Path, quick: bool) -> dict:
    import numpy as np

    from flatbundle.core.app.plots import convergence_plot
    from flatbundle.core.manifolds.platycosms import platycosm
    from flatbundle.core.stages.spectrum.spectrum import compute_spectrum

    ns = {1: (4, 6, 8, 12) if quick else (4, 6, 8, 12, 16, 24),
          2: (3, 4, 6) if quick else (3, 4, 6, 8, 12)}
    h, lam = {}, {}
    for order, sizes in ns.items():
        label = f"T³ λ1, P{order}"
        h[label] = [1.0 / n for n in sizes]
        lam[label] = [float(np.sort(compute_spectrum(platycosm("torus3", n), order=order,
                                                     k=8).eigenvalues)[1]) for n in sizes]
    convergence_plot(h, lam, 4 * math.pi ** 2, out,
                     title="flat 3-torus R³/Z³, trivial bundle: λ1 = 4π²")
    return {"class": "trivial", "eigenvalue": lam["T³ λ1, P2"][-1]}


def plot_seifert_weber(out: Path, quick: bool) -> dict:
    cmd = [sys.executable, str(REPO / "scripts" / "seifert_weber_view.py"), "--carved",
           "--m", "6" if quick else "8", "--out", str(out.with_suffix(""))]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    if proc.returncode != 0:
        raise RuntimeError(f"seifert_weber_view failed:\n{proc.stderr[-2000:]}")
    out.with_suffix(".obj").unlink(missing_ok=True)
    import ast

    topo = next((ast.literal_eval(ln) for ln in proc.stdout.splitlines() if ln.startswith("{")),
                {})
    lam = next((ln.split("[", 1)[1] for ln in proc.stdout.splitlines()
                if ln.startswith("eigenvalues")), "")
    return {"class": ["K"], **topo, "eigenvalue": float(lam.split()[0]) if lam else None}


def plot_unknot_membrane(where: str):
    def plot(out: Path, quick: bool) -> dict:
        sys.path.insert(0, str(REPO / "scripts"))
        import unknot_membranes as um

        rep = um.membrane(where, 16 if quick else 24, out, size=480 if quick else 1000)
        print(f"{out.stem}: max |z - z0| = {rep['deviation']:.4f}", flush=True)
        return rep

    return plot


PLOTTERS = {"fig8-noise-study": plot_noise_study,
            "fig8-resolution-study": plot_resolution_study,
            "fig10-unknot-box": plot_unknot_membrane("box"),
            "fig10-unknot-torus3": plot_unknot_membrane("torus3"), "fig11-isometry": plot_isometry,
            "fig11-convergence": plot_convergence,
            "fig12-seifert-weber": plot_seifert_weber}


def contact_sheet(pngs: list[Path], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    cols = min(4, len(pngs))
    rows = -(-len(pngs) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3.3 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, p in zip(axes.ravel(), pngs, strict=False):
        ax.imshow(plt.imread(p))
        ax.set_title(p.stem, fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=110, facecolor="white")
    plt.close(fig)
    return out


def table_row(name: str, fig: str, rep: dict, caption: str) -> str:
    cls = rep.get("class")
    cls = ",".join(cls) if isinstance(cls, list) else (cls or "")
    lam = rep.get("eigenvalue")
    lam = f"{lam:.4g}" if isinstance(lam, float) and math.isfinite(lam) else ""
    cells = [name, fig, cls or "trivial", str(rep.get("euler_characteristic", "")),
             {True: "yes", False: "no"}.get(rep.get("orientable"), ""),
             str(rep.get("boundary_loops", "")), lam, caption]
    return "| " + " | ".join(cells) + " |"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="output folder (required)")
    ap.add_argument("--quick", action="store_true",
                    help="coarse meshes, 480 px, 8 samples, fewer φ (a few minutes)")
    ap.add_argument("--only", nargs="+", default=None, metavar="PREFIX",
                    help="only the figures whose name starts with one of these")
    ap.add_argument("--list", action="store_true", help="list the figures and exit")
    ap.add_argument("--size", type=int, default=None, help="render width (1280; quick 480)")
    ap.add_argument("--samples", type=int, default=None, help="Cycles samples (64; quick 8)")
    ap.add_argument("--resolution", default=None, help="mesh resolution (default; quick coarse)")
    ap.add_argument("--study-json", type=Path, default=None,
                    help="rows of a resolution study (benchmarks/bench_resolution_study.py) "
                         "for fig8-resolution-study; without it the recorded study "
                         "(benchmarks/results/resolution_study.json), or with --quick a "
                         "tiny study")
    args = ap.parse_args(argv)
    global STUDY_JSON
    STUDY_JSON = args.study_json
    args.size = args.size or (480 if args.quick else 1280)
    args.samples = args.samples or (8 if args.quick else 64)
    args.resolution = args.resolution or ("coarse" if args.quick else "default")
    renders = catalogue(args.quick)
    names = sorted([*renders, *PLOTS], key=lambda n: int(n[3:].split("-")[0]))  # by figure
    if args.only:
        names = [n for n in names if any(n == p or (p not in names and n.startswith(p))
                                         for p in args.only)]
        if not names:
            raise SystemExit(f"--only {args.only}: no such figure; see --list")
    if args.list:
        for n in names:
            print(n, "—", renders[n][3] if n in renders else PLOTS[n][1])
        return 0
    if args.out is None:
        ap.error("--out DIR is required")
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    rows, pngs, t0 = [], [], time.perf_counter()
    for n in names:
        t = time.perf_counter()
        if n in renders:
            fig, preset, extra, caption = renders[n]
            rep = run_render(n, preset, extra, out, args)
        else:
            (fig, caption), rep = PLOTS[n], PLOTTERS[n](out / f"{n}.png", args.quick)
        png = out / f"{n}.png"
        if not png.is_file() or png.stat().st_size == 0:
            raise RuntimeError(f"{n}: no PNG written")
        pngs.append(png)
        rows.append(table_row(n, fig, rep, caption))
        print(f"{n}: {time.perf_counter() - t:.1f} s", flush=True)
    if len(pngs) > 1:
        contact_sheet(pngs, out / "contact_sheet.png")
    head = ("| figure | paper | class | χ | orientable | boundary loops | λ | shows |\n"
            "|---|---|---|---|---|---|---|---|")
    table = "\n".join([head, *rows])
    (out / "figures.md").write_text(table + f"\n\n{len(pngs)} figures in "
                                    f"{time.perf_counter() - t0:.0f} s\n")
    print(table)
    print(f"wrote {len(pngs)} figures to {out} in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
