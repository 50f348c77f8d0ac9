"""The paper's algorithm (§9) end to end: the one orchestration path.

A *domain* (a mesh with its named loops and component names, :class:`..mesh.domain.Domain`)
goes into one :class:`Pipeline`. Its topology (stage 1) carries the named basis of
H^1(M;Z2) from construction (:class:`..stages.topology.naming.ClassBasis`), so a class — a 0/1
vector or a list of loop names to flip around — means the same in every command, in Python and in
the Blender panel. Then stage 2–3 (ω and ψ), stage 4 (spectrum) and stage 5 (zero set, cuts).

What a change of settings does not invalidate is kept: the topology and basis survive a new
class, the assembled pencil and its factorization survive a larger k or a new eigen index
(one :class:`..stages.spectrum.spectrum.SpectralProblem` per (class, order)), and a zero set is
extracted once per (class or character, order, eigen index) while the eigenvector it comes
from is the same (:meth:`Pipeline.surface`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputError
from ..mesh.domain import Domain
from ..mesh.tetmesh import MeshError, TetMesh
from ..progress import CancelCheck, Cancelled, Progress, never_cancel, no_progress
from ..stages.bundle.bundle import Bundle, BundleError, make_bundle, trivial_bundle, z2_phase
from ..stages.topology.naming import ClassBasis, NamingError
from .query import settled_k
from .results import CharacterSection, PipelineResult, flipped_loops

if TYPE_CHECKING:  # the stages are imported where they run (a light import of the Pipeline)
    from ..stages.spectrum.spectrum import SpectralProblem, Spectrum
    from ..stages.surfaces.cuts import HarmonicCut
    from ..stages.surfaces.zeroset import ZeroSurface
    from ..stages.topology.homology import Topology

__all__ = ["CROSSINGS", "CharacterSection", "Pipeline", "PipelineResult", "check_crossings",
           "flipped_loops", "run_pipeline"]

Class = tuple[int, ...]

#: eigenvalues this close (relative) count as one degenerate eigenvalue in reports
MULTIPLICITY_RTOL = 1e-6
#: characters whose bundle and spectral problems a Pipeline keeps (a slider in the add-on
#: asks for a new one at every position; the least recently used are dropped)
MAX_CHARACTERS = 4
#: zero sets (surfaces, nodal curves) a Pipeline keeps, the least recently made dropped first
MAX_SURFACES = 8
#: the zero surfaces a Pipeline makes (``Pipeline.crossings``; ``--crossings`` on the CLI)
CROSSINGS = ("resolve", "raw")


def check_crossings(mode: str) -> str:
    """``mode`` if it is one of :data:`CROSSINGS`, else an :class:`InputError` naming them."""
    if mode not in CROSSINGS:
        raise InputError(f"crossings must be one of {', '.join(CROSSINGS)}, not {mode!r}",
                         field="crossings", value=mode, allowed=list(CROSSINGS))
    return mode


class Pipeline:
    """Runs the stages on one domain and keeps their results between queries.

    ``crossings``: ``"resolve"`` (default) makes each zero surface that of the eigenfunction
    with its near-crossings decided one way (:mod:`..stages.surfaces.crossings`), ``"raw"`` keeps
    the plain zero set; a surface made under one mode is cached apart from the other.
    ``default_flip``: the class a query without ``holonomy``/``flip`` means — loop names (a
    preset's ``[bundle] flip``), ``"all"`` (every generator, the default) or ``"none"``.
    """

    def __init__(self, domain: Domain | TetMesh, progress: Progress | None = None,
                 cancel: CancelCheck | None = None, solver: str = "auto",
                 default_flip: tuple[str, ...] | list[str] | str = "all",
                 crossings: str = "resolve") -> None:
        self.domain = domain if isinstance(domain, Domain) else Domain.of_mesh(domain)
        self.mesh = self.domain.mesh
        self.solver = solver
        self.progress = progress or no_progress
        self.cancel = cancel or never_cancel
        self.default_flip = default_flip
        self.crossings = check_crossings(crossings)
        self._bundles: dict[Class, Bundle] = {}
        self._problems: dict[tuple, SpectralProblem] = {}
        self._zero_sets: dict[tuple, tuple[np.ndarray, Any]] = {}
        self.timings: dict[str, float] = {}

    # ------------------------------------------------------------------ helpers
    def _check(self) -> None:
        if self.cancel():
            raise Cancelled("cancelled")

    def _timed(self, name: str, fn: Callable[[], Any]) -> Any:
        self._check()
        self.progress(name, 0.0)
        t0 = time.perf_counter()
        out = fn()
        self.timings[name] = self.timings.get(name, 0.0) + time.perf_counter() - t0
        return out

    @staticmethod
    def _check_eigen(prob: SpectralProblem, eigen: int, order: int) -> int:
        """The number of eigenpairs ``prob`` gives
        (:func:`..stages.spectrum.spectrum.max_eigenpairs`),
        after checking that eigenfunction index ``eigen`` is below it (one-line error)."""
        from ..stages.spectrum.spectrum import max_eigenpairs

        kmax = max_eigenpairs(int(prob.dofs))
        if not 0 <= int(eigen) < kmax:
            raise InputError(f"eigen index {eigen} is out of range: this mesh gives {kmax} "
                             f"eigenpairs at order {order} ({prob.dofs} degrees of freedom), "
                             f"so the index is 0 to {kmax - 1}",
                             field="eigen", value=int(eigen), limit=kmax - 1)
        return kmax

    def _zero_set(self, key: tuple, vec: np.ndarray, make: Callable[[], Any]) -> Any:
        """``make()`` (a zero set of eigenvector ``vec``) once per ``key`` = (class or
        character key, order, eigen index): reused while the spectrum still gives this very
        vector (a larger k solves again, and may return another basis of a degenerate
        eigenspace). The zero set depends on nothing else (the mesh and ψ are fixed by the
        key). Its arrays are made read-only: callers share one object and must not modify
        it (copy first)."""
        hit = self._zero_sets.pop(key, None)
        if hit is None or not np.array_equal(hit[0], vec):
            hit = (np.array(vec), _read_only(make()))
        self._zero_sets[key] = hit  # (re)inserted last: the most recently used
        for old in list(self._zero_sets)[: max(0, len(self._zero_sets) - MAX_SURFACES)]:
            del self._zero_sets[old]
        return hit[1]

    # ------------------------------------------------------------------ stage 1
    @cached_property
    def topology(self) -> Topology:
        """Stage 1: H_1(M;Z), Betti numbers, Z2 and integer cocycles (computed once), checked
        against the H_1 the domain declares it must have (``info["expected_h1"]``), if any."""
        from ..stages.topology.homology import compute_topology

        topo = self._timed("topology", lambda: compute_topology(self.mesh))
        want = self.domain.info.get("expected_h1")
        if want and (topo.h1_rank, list(topo.h1_torsion)) != (want["rank"], want["torsion"]):
            raise MeshError(
                f"this mesh has H_1 rank {topo.h1_rank} and torsion {list(topo.h1_torsion)}, but "
                f"the domain has rank {want['rank']} and torsion {want['torsion']}: "
                f"{want.get('why', 'the mesh does not resolve the domain; refine it')}")
        return topo

    @cached_property
    def basis(self) -> ClassBasis:
        """The named basis of H^1(M;Z2) every query refers to (fixed once computed)."""
        from ..stages.topology.naming import class_basis

        topo = self.topology
        return self._timed("naming", lambda: class_basis(
            self.mesh, topo, list(self.domain.loops), list(self.domain.component_names)))

    @property
    def generator_names(self) -> list[str]:
        return list(self.basis.names)

    # ------------------------------------------------------------------ classes
    def resolve(self, holonomy: list[int] | None = None, flip: list[str] | None = None
                ) -> Class:
        """The class as a 0/1 vector in :attr:`basis`: from ``holonomy`` or ``flip`` (loop
        names), else the pipeline's default class. Raises :class:`BundleError`."""
        basis = self.basis
        try:
            if holonomy is None and flip is None:
                return self.default_class
            return basis.vector(holonomy, flip)
        except NamingError as exc:
            raise BundleError(exc.template, field=exc.field, value=exc.value, limit=exc.limit,
                              allowed=exc.allowed) from exc

    @cached_property
    def default_class(self) -> Class:
        basis = self.basis
        mode = self.default_flip
        if mode == "none":
            return (0,) * basis.n
        if mode == "all" or not mode or basis.n == 0:
            return (1,) * basis.n
        try:
            return basis.vector(flip=list(mode))
        except NamingError:  # the named loops are dependent or leave the mesh
            return (1,) * basis.n

    def class_name(self, h: Class) -> str:
        return self.basis.name_of(h)

    # ------------------------------------------------------------------ stages 2-3
    def bundle(self, h: Class) -> Bundle:
        """Stages 2–3: ω = (−1)^{Σ h_i γ_i} and its transition values ψ (§6)."""
        h = tuple(int(x) for x in h)
        if h not in self._bundles:
            if not any(h):
                self._bundles[h] = trivial_bundle(self.mesh)
            else:
                phase = z2_phase(self.basis.cocycles, list(h))
                self._bundles[h] = self._timed("bundle", lambda: make_bundle(self.mesh, phase))
        return self._bundles[h]

    # ------------------------------------------------------------------ stage 4
    def _problem(self, key: tuple, bundle: Bundle, order: int) -> SpectralProblem:
        from ..stages.spectrum.spectrum import SpectralProblem

        if key not in self._problems:
            cls = SpectralProblem
            if self.solver.startswith("slepc"):  # PETSc/SLEPc under MPI (core/parallel)
                from ..parallel.slepc_solver import SlepcProblem as cls
            self._problems[key] = self._timed("assembly", lambda: cls(
                self.mesh, bundle.psi(order), order=order, solver=self.solver))
        return self._problems[key]

    def _lowest(self, prob: SpectralProblem, k: int) -> Spectrum:
        """``prob.lowest(k)`` timed as ``spectrum`` and split into ``factorization`` (of A − σB,
        once per problem) and ``eigensolve`` (the rest), so reports show where time goes."""
        f0 = prob.timer.factor
        t0 = time.perf_counter()
        out = self._timed("spectrum", lambda: prob.lowest(k, cancel=self.cancel,
                                                          progress=self.progress))
        fact = max(prob.timer.factor - f0, 0.0)
        if fact > 0:
            self.timings["factorization"] = self.timings.get("factorization", 0.0) + fact
        self.timings["eigensolve"] = (self.timings.get("eigensolve", 0.0)
                                      + time.perf_counter() - t0 - fact)
        return out

    def spectrum(self, h: Class, order: int = 1, k: int = 10) -> Spectrum:
        """Stage 4: the lowest k eigenpairs of the bundle Laplacian (P1 or P2), every copy of
        the k-th eigenvalue included; the factorization is kept for larger k."""
        h = tuple(int(x) for x in h)
        prob = self._problem((h, int(order)), self.bundle(h), int(order))
        return self._lowest(prob, int(k))

    @cached_property
    def _free_basis(self) -> tuple[np.ndarray, bool]:
        from ..stages.topology.naming import integer_dual_basis, loop_periods

        Z = np.atleast_2d(np.asarray(self.topology.integer_cocycles, dtype=np.int64))
        loops = list(self.domain.loops)
        if Z.shape[0] and len(loops) == Z.shape[0]:
            try:
                C = integer_dual_basis(Z, loop_periods(self.mesh, Z, loops, integer=True))
            except ValueError:  # a loop leaves the mesh
                C = None
            if C is not None:
                return C, True
        return Z, False

    @property
    def free_cocycles(self) -> np.ndarray:
        """Integer cocycles z_j the ``phases`` θ_j refer to (ω = exp(2πi Σ θ_j z_j)): dual to
        the named loops when those are a basis of H_1 mod torsion (so θ_j is the holonomy
        phase around loop j, e.g. the meridian of a knot), else the topology's own basis."""
        return self._free_basis[0]

    @property
    def phase_loops(self) -> list[str]:
        """Names of the loops the ``phases`` are holonomies around ([] when they refer to the
        topology's own basis)."""
        if not self._free_basis[1]:
            return []
        names = list(self.domain.component_names)[: len(self.domain.loops)]
        return names + [f"loop {j + 1}" for j in range(len(names), len(self.domain.loops))]

    def _character_key(self, free, torsion) -> tuple:
        topo = self.topology
        free = tuple(float(x) for x in (free or []))
        torsion = tuple(int(x) for x in (torsion or []))
        if not all(np.isfinite(free)):
            raise BundleError("$phases must be finite numbers (turns, e.g. 0.5)",
                              field="phases", value=list(free))
        if free and len(free) != topo.h1_rank:
            raise BundleError(f"$phases needs {topo.h1_rank} entries (one per free generator "
                              f"of H_1), got {len(free)}", field="phases", value=list(free),
                              limit=int(topo.h1_rank))
        if torsion and len(torsion) != len(topo.torsion_orders):
            raise BundleError(f"$roots needs {len(topo.torsion_orders)} integers (torsion "
                              f"orders {list(topo.torsion_orders)}), got {len(torsion)}",
                              field="roots", value=list(torsion),
                              limit=len(topo.torsion_orders))
        return ("character", free, torsion)

    def character_bundle(self, free: list[float] | None = None,
                         torsion: list[int] | None = None) -> Bundle:
        """Stages 2–3 for the character of H_1 with U(1) phases ``free`` (turns, one per free
        generator, :attr:`free_cocycles`) and roots of unity exp(2πi k_i/d_i) (``torsion``, one
        per torsion summand Z_{d_i}), paper §8. Real (ψ = ±1) when every holonomy is ±1."""
        from ..stages.bundle.bundle import character_phase

        key = self._character_key(free, torsion)
        if key not in self._bundles:
            self._evict_characters(keep=MAX_CHARACTERS - 1)
            phase = character_phase(self.topology, list(key[1]), list(key[2]),
                                    free_cocycles=self.free_cocycles if key[1] else None)
            self._bundles[key] = self._timed("bundle", lambda: make_bundle(self.mesh, phase))
        return self._bundles[key]

    def character_spectrum(self, free: list[float] | None = None,
                           torsion: list[int] | None = None, order: int = 1,
                           k: int = 10) -> Spectrum:
        """Stage 4 for a complex flat bundle (:meth:`character_bundle`); the Laplacian is
        Hermitian (§8)."""
        key = (*self._character_key(free, torsion), int(order))
        prob = self._problem(key, self.character_bundle(free, torsion), int(order))
        return self._lowest(prob, int(k))

    def forget_character(self, free: list[float] | None = None,
                         torsion: list[int] | None = None) -> None:
        """Drop the bundle and the spectral problems of one character (a sweep over many
        phases keeps memory flat)."""
        key = self._character_key(free, torsion)
        self._bundles.pop(key, None)
        for pk in [pk for pk in self._problems if pk[:3] == key]:
            del self._problems[pk]
        for zk in [zk for zk in self._zero_sets if zk[0] == key]:
            del self._zero_sets[zk]

    def _evict_characters(self, keep: int) -> None:
        """Drop the least recently made characters beyond ``keep`` (dicts keep insertion
        order)."""
        chars = [key for key in self._bundles if key and key[0] == "character"]
        for key in chars[: max(0, len(chars) - keep)]:
            self.forget_character(list(key[1]), list(key[2]))

    def character_section(self, free: list[float] | None = None,
                          torsion: list[int] | None = None, order: int = 1, k: int = 10,
                          eigen: int = 0) -> CharacterSection:
        """Stage 5 for a character: eigenfunction ``eigen`` and its zero set — nodal curves
        for a complex bundle (:func:`..stages.surfaces.nodal.nodal_curves`), the zero surface when
        every holonomy is ±1 (a real bundle, e.g. phase ½). Raises :class:`BundleError` for the
        trivial bundle's constant ground state."""
        from ..stages.surfaces.nodal import nodal_curves
        from ..stages.surfaces.zeroset import zero_surface

        ckey = (*self._character_key(free, torsion), int(order))
        kmax = self._check_eigen(self._problem(ckey, self.character_bundle(free, torsion),
                                               int(order)), eigen, order)
        # one eigenvalue past λ_eigen (if the mesh has it), to count λ_eigen's multiplicity
        spec = self.character_spectrum(free, torsion, order,
                                       settled_k(k, eigen, beyond=1, kmax=kmax))
        b = self.character_bundle(free, torsion)
        lam = spec.eigenvalues
        if b.trivial and lam[eigen] < 1e-8 * max(1.0, abs(float(lam[-1]))):
            raise BundleError(f"eigenfunction {eigen} of the trivial bundle is constant and has "
                              "no zero set: choose other $phases or a higher $eigen",
                              field="eigen", value=int(eigen))
        vec = np.asarray(spec.eigenvectors[:, eigen])
        tol = MULTIPLICITY_RTOL * max(abs(float(lam[eigen])), abs(float(spec.shift)) / 0.01)
        mult = int(np.count_nonzero(np.abs(lam - lam[eigen]) <= tol))
        key = (self._character_key(free, torsion), int(order), int(eigen))
        if b.real:
            zs = self._zero_set(key, vec, lambda: self._timed("surface", lambda: zero_surface(
                self.mesh, vec, b.psi(order), order=order)))
            return CharacterSection(spec, b, eigen, vec, mult, surface=zs)
        nc = self._zero_set(key, vec, lambda: self._timed("nodal", lambda: nodal_curves(
            self.mesh, vec, b.psi(order), order)))
        return CharacterSection(spec, b, eigen, vec, mult, curves=nc)

    # ------------------------------------------------------------------ stage 5
    def surface(self, h: Class, order: int = 1, k: int = 10, eigen: int = 0,
                crossings: str | None = None) -> ZeroSurface:
        """Stage 5: the zero set of eigenfunction ``eigen`` in the local trivializations,
        with its near-crossings resolved unless ``crossings`` (default
        :attr:`crossings`) is ``"raw"`` (:meth:`_resolved`). Extracted once per class,
        order, eigen index and mode while the eigenvector is the same; shared and
        read-only: see :meth:`_zero_set`."""
        from ..stages.surfaces.zeroset import zero_surface

        h = tuple(int(x) for x in h)
        mode = check_crossings(self.crossings if crossings is None else crossings)
        self._check_eigen(self._problem((h, int(order)), self.bundle(h), int(order)), eigen,
                          order)
        spec = self.spectrum(h, order, settled_k(k, eigen))
        b = self.bundle(h)
        if b.trivial and spec.eigenvalues[eigen] < 1e-8 * max(
                1.0, abs(float(spec.eigenvalues[-1]))):
            if self.basis.n == 0:
                raise BundleError(
                    "H^1(M;Z2) = 0 here, so there is no nontrivial real line bundle and the "
                    "lowest eigenfunction (a constant) has no zero surface: choose a higher "
                    "$eigen", field="eigen", value=int(eigen))
            raise BundleError(
                f"eigenfunction {eigen} of the trivial bundle is constant (on each connected "
                "piece) and has no zero set: choose a nontrivial class ($flip / $holonomy) "
                "or a higher $eigen", field="eigen", value=int(eigen))
        vec = np.asarray(spec.eigenvectors[:, eigen])
        if mode == "raw":
            return self._zero_set((h, int(order), int(eigen)), vec, lambda: self._timed(
                "surface", lambda: zero_surface(self.mesh, vec, b.psi(order), order=order)))
        return self._zero_set((h, int(order), int(eigen), mode), vec,
                              lambda: self._resolved(h, order, k, eigen, vec))

    def _resolved(self, h: Class, order: int, k: int, eigen: int, vec: np.ndarray
                  ) -> ZeroSurface:
        """The zero set of ``vec`` with its near-crossings decided
        (:func:`..stages.surfaces.crossings.resolve_section`; the factors, solved only when asked
        for, are the generators' lowest eigenfunctions when ``vec`` is the lowest of a class that
        flips several). Its topology gains ``crossings``: what was done, and the raw zero
        set's χ, loops, components and orientability when a node changed side."""
        from ..stages.surfaces.crossings import resolve_section, smooth_resolved
        from ..stages.surfaces.surftopo import TOPOLOGY_KEYS
        from ..stages.surfaces.zeroset import zero_surface

        psi = self.bundle(h).psi(order)
        gens = [i for i, x in enumerate(h) if x] if eigen == 0 else []
        classes = [self.generator_class(i) for i in gens] if len(gens) >= 2 else []
        solves = [0.0]  # the factors' solves are timed by their own stages

        def factors() -> list:
            t0 = time.perf_counter()
            out = [(self.spectrum(c, order, k).eigenvectors[:, 0], self.bundle(c).psi(order))
                   for c in classes]
            solves[0] += time.perf_counter() - t0
            return out

        self._check()
        t0 = time.perf_counter()
        res, info = resolve_section(self.mesh, vec, psi, order, factors if classes else None)
        self.timings["crossings"] = (self.timings.get("crossings", 0.0)
                                     + time.perf_counter() - t0 - solves[0])
        if res.moved_nodes:
            raw = self.surface(h, order, k, eigen, crossings="raw").topology()
            info["raw"] = {key: raw[key] for key in TOPOLOGY_KEYS}
        surf = self._timed("surface", lambda: zero_surface(
            self.mesh, res.values if res.moved_nodes else vec, psi, order=order))
        if res.resolved:
            info["smoothed_vertices"] = smooth_resolved(surf, res.region_nodes)
        surf.crossings = info
        return surf

    def cut(self, h: Class, phi: float = 0.5) -> tuple[ZeroSurface, HarmonicCut]:
        """The harmonic cut {u ≡ φ mod 1} of the class h (§10.3): (surface, potential).
        Raises :class:`..stages.surfaces.cuts.CutError` when h has no integer lift."""
        from ..stages.surfaces.cuts import cut_surface, harmonic_potential, integer_lift

        if not np.isfinite(phi):
            raise BundleError("$phi must be a finite number (the level of the cut, mod 1)",
                              field="phi", value=float(phi))
        c = integer_lift(self.mesh, self.topology, self.basis, h)
        hc = self._timed("cut", lambda: harmonic_potential(self.mesh, c))
        return cut_surface(self.mesh, hc, phi), hc

    def generator_class(self, i: int) -> Class:
        """The class dual to generator i (0-based, the basis order): holonomy −1 around it
        only. Raises :class:`InputError` (a ValueError) when there is no such generator."""
        n = self.basis.n
        if n == 0:
            raise ValueError("H^1(M;Z2) = 0 here, so there is no nontrivial real line bundle "
                             "and no class to cut along")
        if not 0 <= i < n:
            raise InputError(f"$generator {i} is out of range: there are {n} generators "
                             f"({', '.join(self.generator_names) or 'none'})",
                             field="generator", value=int(i), limit=n - 1)
        return tuple(int(j == i) for j in range(n))

    def run(self, holonomy: list[int] | None = None, order: int = 1, k: int = 10,
            eigen: int = 0, with_surface: bool = True, flip: list[str] | None = None
            ) -> PipelineResult:
        """Topology, bundle, spectrum and (optionally) zero surface of one class."""
        h = self.resolve(holonomy, flip)
        self._check_eigen(self._problem((h, int(order)), self.bundle(h), int(order)), eigen,
                          order)
        k = settled_k(k, eigen)
        spec = self.spectrum(h, order, k)
        surf = self.surface(h, order, k, eigen) if with_surface else None
        self.progress("done", 1.0)
        return PipelineResult(mesh=self.mesh, topology=self.topology, basis=self.basis,
                              holonomy=h, bundle=self.bundle(h), spectrum=spec, eigen=eigen,
                              surface=surf, timings=dict(self.timings))


def _read_only(obj: Any) -> Any:
    """``obj`` with its array attributes made read-only (a cached zero set is shared)."""
    for value in vars(obj).values():
        if isinstance(value, np.ndarray):
            value.flags.writeable = False
    return obj


def run_pipeline(mesh: TetMesh | Domain, holonomy: list[int] | None = None, order: int = 1,
                 k: int = 10, eigen: int = 0, progress: Progress | None = None,
                 cancel: CancelCheck | None = None, with_surface: bool = True,
                 flip: list[str] | None = None) -> PipelineResult:
    """Topology, bundle, spectrum and zero surface of one class on one mesh or domain."""
    return Pipeline(mesh, progress, cancel).run(holonomy, order, k, eigen, with_surface, flip)
