"""The Python facade: `load` a mesh, `synthesize` grasps, get a `Result`.

Every command (`graspkit run`, `sample`, `close`, `experiment`, `view`, `batch`) goes through
these functions, so the pipeline (strategies, hierarchy and its cache, the fingertip model, the
multilevel problem, the runs and the result document) is wired in one place::

    import graspkit
    result = graspkit.synthesize("meshes/bean.off", contacts=3, reach=0.5)
    result.grasp.points, result.grasp.quality

A mesh can be a file path, a `graspkit.mesh.Mesh`, an Open3D ``TriangleMesh``, a
``trimesh.Trimesh`` or a ``(vertices, faces)`` pair of arrays.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import importlib.resources
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from graspkit.errors import GraspkitError
from graspkit.settings import Settings, strategy_name

if TYPE_CHECKING:
    from graspkit.collision import Feasibility
    from graspkit.hierarchy import Hierarchy
    from graspkit.mesh import Mesh
    from graspkit.multilevel import Problem, Run, Strategies
    from graspkit.result import Result

#: grasps one hill-climbing step may compare (a product of m neighbourhoods): above the first a
#: warning (minutes, gigabytes), above the second a refusal with the estimate
WARN_CANDIDATES, MAX_CANDIDATES = 20_000_000, 200_000_000

Log = Callable[[str], None]
#: progress(done, total or None for a time budget, the run just finished)
Progress = Callable[[int, "int | None", "Run"], None]


# --------------------------------------------------------------------------- meshes


def load(source: Any, name: str | None = None) -> Mesh:
    """A cleaned, outward-oriented, normalised `Mesh` from any supported source.

    `source`: a path (OFF, PLY, OBJ, STL), a `Mesh` (returned as is), an Open3D ``TriangleMesh``,
    a ``trimesh.Trimesh`` or ``(vertices, faces)`` arrays. `name` labels an in-memory mesh in
    errors and results. Bad input is a GraspkitError naming the source and the problem.
    """
    from graspkit import mesh as meshmod

    if isinstance(source, meshmod.Mesh):
        return source
    if isinstance(source, str | os.PathLike):
        return meshmod.load(source)
    vertices, faces = _arrays(source, name or "<arrays>")
    return meshmod.prepare(vertices, faces, name or "<arrays>")


def _arrays(source: Any, label: str) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) float, faces (F, 3) int) of an in-memory mesh, checked."""
    if isinstance(source, tuple | list) and len(source) == 2:
        vertices, faces = source
    elif hasattr(source, "vertices") and hasattr(source, "faces"):  # trimesh.Trimesh and look-alikes
        vertices, faces = source.vertices, source.faces
    elif hasattr(source, "vertices") and hasattr(source, "triangles"):  # Open3D TriangleMesh
        vertices, faces = source.vertices, source.triangles
    else:
        raise GraspkitError(
            label, f"cannot read a mesh from a {type(source).__name__}: give a path, a Mesh, an Open3D "
            "TriangleMesh, a trimesh.Trimesh or (vertices, faces) arrays"
        )  # fmt: skip
    from graspkit.mesh import check_arrays

    return check_arrays(vertices, faces, label)


#: a mesh file this large (bytes), or a mesh with this many faces, gets a line when each stage starts
LARGE_FILE, LARGE_MESH = 16 << 20, 200_000


def _announcing(label: str, settings: Settings, on_mesh: Callable[[Mesh], None] | None, log: Log | None,
                t0: float) -> Callable[[Mesh], None] | None:  # fmt: skip
    """`on_mesh`, first saying (for a large mesh, or a slow read) that the hierarchy build starts."""
    if log is None:
        return on_mesh

    def announce(model: Mesh) -> None:
        seconds = time.perf_counter() - t0
        if len(model.faces) >= LARGE_MESH or seconds > 5.0:
            log(f"graspkit: {label}: {len(model.faces)} faces read and cleaned in {seconds:.1f} s; "
                f"building the hierarchy ({settings.levels} coarsening steps)...")  # fmt: skip
        if on_mesh is not None:
            on_mesh(model)

    return announce


def mesh_and_hierarchy(
    source: Any, settings: Settings, name: str | None = None, on_mesh: Callable[[Mesh], None] | None = None,
    log: Log | None = None,
) -> tuple[str, Mesh, Hierarchy, dict[str, Any]]:  # fmt: skip
    """(label, mesh, hierarchy, loading info) for a source; files go through the on-disk cache.
    `on_mesh(mesh)` is called before a hierarchy is built (not when it comes from the cache);
    `log` hears when each long stage of a large mesh starts."""
    from graspkit import hierarchy as hier
    from graspkit.cache import load_hierarchy

    t0 = time.perf_counter()
    if isinstance(source, str | os.PathLike):
        path = str(source)
        try:
            size = os.path.getsize(path)
        except OSError:
            size = 0
        if log is not None and size >= LARGE_FILE:
            log(f"graspkit: {path}: reading {size / 2**20:.0f} MiB (parsing, cleaning, orienting)...")
        announce = _announcing(path, settings, on_mesh, log, t0)
        model, hierarchy, loading = load_hierarchy(path, settings.levels, settings.top_faces, settings.cache, announce)
        return path, model, hierarchy, loading
    model = load(source, name)
    t1 = time.perf_counter()
    announce = _announcing(name or "<arrays>", settings, on_mesh, log, t0)
    if announce is not None:
        announce(model)
    hierarchy = hier.build(model, settings.levels, settings.top_faces)
    loading = {"load_s": t1 - t0, "hierarchy_s": time.perf_counter() - t1, "cache": "off"}
    return name or "<arrays>", model, hierarchy, loading


# --------------------------------------------------------------------------- wiring


def strategies(settings: Settings) -> tuple[Strategies, dict[str, dict[str, Any]]]:
    """The search's strategies for `settings` and the options each was built with.

    Names are looked up in the registry (entry points and `graspkit.plugin.register`) and built
    with their options; objects are checked against their group's interface. --mu and
    --cone-edges reach a quality that declares ``mu``/``edges``; a digit neighbourhood is a ring.
    """
    from graspkit import multilevel
    from graspkit.plugin import registry

    selected = settings.selected()
    names = {g: v for g, v in selected.items() if isinstance(v, str)}
    base: dict[str, dict[str, Any]] = {"quality": {"mu": settings.mu, "edges": settings.cone_edges}}
    if isinstance(settings.neighborhood, str) and settings.neighborhood.isdigit():
        base["neighborhood"] = {"eta": int(settings.neighborhood)}
    given = {g: v for g, v in settings.options.items() if g in names}
    unknown = sorted(set(settings.options) - set(names))
    for group in unknown:
        if settings.options[group]:
            raise GraspkitError("options", f"options for {group!r}, which is not a registered strategy of this run")
    built, used = registry.build(names, (), base, given)
    for group, obj in selected.items():
        if group in names:
            continue
        problem = registry.interface_problem(group, obj)
        if problem:
            raise GraspkitError(registry.keyword(group), f"{strategy_name(obj)}: {problem}")
        built[group], used[group] = obj, {}
    return (
        multilevel.Strategies(
            quality=built["quality"],
            reachability=built["reachability"],
            neighborhood=built["neighborhood"],
            initializer=built["initializer"],
            reach=settings.reach,
            alpha=settings.alpha,
            exhaustive=settings.exhaustive,
            objective=settings.objective,
            beam=settings.beam,
            beam_max=settings.beam_max,
            kicks=settings.kicks,
        ),
        used,
    )


def _finger(model: Mesh, settings: Settings) -> Any:
    """The fingertip of `settings` in the mesh's normalised units; GraspkitError if it is too large."""
    from graspkit import collision

    radius, length = settings.finger_radius, settings.finger_length
    r = collision.DEFAULT_RADIUS if radius is None else radius / model.scale
    if r > 1.0 or length / model.scale > 10.0:
        raise GraspkitError(
            "finger_radius" if r > 1.0 else "finger_length",
            f"a fingertip of radius {r * model.scale:.4g} and length {length:.4g} is larger than the object "
            f"(radius {model.scale:.4g}; limits: radius 1x, length 10x the object's radius)",
        )
    return collision.Fingertip(r, length / model.scale)


#: level-0 faces from which a first run checks level 0's fingertips in a child process while it
#: builds the hierarchy (smaller meshes check in a fraction of the fork's cost)
OVERLAP_FACES = 20_000


class _EarlyFingertip:
    """`mesh_and_hierarchy`'s `on_mesh`: starts the level-0 fingertip check (`collision.Level0Check`)
    beside the hierarchy's build, when the run may use a second core (`--workers` other than 1)."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.check: Any = None

    def __call__(self, model: Mesh) -> None:
        from graspkit import collision

        if len(model.faces) < OVERLAP_FACES:
            return
        try:
            finger = _finger(model, self.settings)
        except GraspkitError:
            return  # reported by fingertip_masks, after the hierarchy, as without the overlap
        try:
            self.check = collision.Level0Check(model.vertices, model.faces, finger)
        except Exception:  # no child here (resources, a daemonic process): checked in-process later
            self.check = None

    def result(self, hierarchy: Hierarchy, finger: Any) -> tuple[np.ndarray, float] | None:
        check, self.check = self.check, None
        return None if check is None else check.result(hierarchy.levels[0], finger)

    def close(self) -> None:
        if self.check is not None:
            self.check.close()
            self.check = None

    @staticmethod
    def wanted(settings: Settings) -> bool:
        import multiprocessing as mp

        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        return (
            settings.fingertip
            and settings.workers != 1
            and cores > 1
            and "fork" in mp.get_all_start_methods()
            and not mp.current_process().daemon  # a daemonic process may not have children
        )


def fingertip_masks(
    path: str,
    model: Mesh,
    hierarchy: Hierarchy,
    settings: Settings,
    cache_key: str | None = None,
    early: _EarlyFingertip | None = None,
) -> Feasibility | None:
    """The fingertip model of `settings` (input units) and its per-level masks; None when off.

    With the `cache_key` of the hierarchy's cache entry, the masks are read from and stored beside
    it, keyed by the fingertip model as well, so a cached run skips the fcl checks. `early`: a
    level-0 check started while the hierarchy was built, used when it checked these contacts.
    """
    if not settings.fingertip:
        return None
    from graspkit import cache, collision

    finger = _finger(model, settings)
    known = None if cache_key is None else cache.load_masks(cache_key, finger, hierarchy)
    level0 = early.result(hierarchy, finger) if early is not None and known is None else None
    exterior = None if known is not None else _exterior(hierarchy)
    feas = collision.level_masks(hierarchy, finger, allowed=known, level0=level0, exterior=exterior)
    if cache_key is not None and known is None:
        cache.save_masks(cache_key, finger, feas.allowed)
    for lv, ok in enumerate(feas.allowed):
        if not ok.any() or (lv == 0 and ok.sum() < settings.contacts):
            raise GraspkitError(
                path,
                f"a fingertip of radius {finger.radius * model.scale:.4g} (length {settings.finger_length:.4g}) fits on "
                f"{int(ok.sum())} of {len(ok)} faces of level {lv}: too large for this object "
                "(try a smaller --finger-radius or --no-collision)",
            )
        if ok.sum() < settings.contacts:
            raise GraspkitError(
                path,
                f"only {int(ok.sum())} faces of level {lv} can take a fingertip, fewer than {settings.contacts} "
                "contacts",
            )
    return feas


def _exterior(hierarchy: Hierarchy) -> np.ndarray | None:
    """Level-0 faces a fingertip can reach from outside (`mesh.exterior_faces`), None when all can.

    Recomputed from level 0 (cheap unless the mesh has several components, one of them closed),
    so a hierarchy from the cache needs to carry nothing more; the mesh's notes count the rest.
    """
    from graspkit.mesh import exterior_faces

    lv0 = hierarchy.levels[0]
    exterior = exterior_faces(lv0.vertices, lv0.faces)
    return None if exterior.all() else exterior


def exterior_masks(hierarchy: Hierarchy) -> list[np.ndarray] | None:
    """The allowed-face masks without a fingertip model: the faces reachable from outside on every
    level (coarse levels by the fingertip masks' rule), None when every face is."""
    from graspkit import collision

    exterior = _exterior(hierarchy)
    return None if exterior is None else collision.derived_masks(hierarchy, exterior)


def problem(hierarchy: Hierarchy, strategies: Strategies, feas: Feasibility | None = None) -> Problem:
    """The multilevel problem: the strategies on the hierarchy, restricted to where a fingertip fits
    (`feas`) or, with the fingertip model off, to the faces reachable from outside."""
    from graspkit import collision, multilevel

    if feas is not None:
        strategies.initializer = collision.FilteredInitializer(strategies.initializer)
    return multilevel.Problem(
        hierarchy,
        strategies,
        allowed=exterior_masks(hierarchy) if feas is None else feas.allowed,
        grasp_filter=None if feas is None else feas.grasp_filter,
    )


def check_work(path: str, hierarchy: Hierarchy, contacts: int, neighborhood: Any, log: Log | None = None) -> None:
    """Warn about, or refuse, with the estimate, a contact count whose neighbourhood products are huge.

    Estimate: the median size of a face's widest ring (eta 2 for adaptive and plugins, the given
    order for a ring) on the top level, to the power m, is the number of grasps one step compares.
    """
    from graspkit.neighborhood import ring

    if hierarchy.levels[-1].n_faces < contacts:
        raise GraspkitError(path, f"top level has {hierarchy.levels[-1].n_faces} faces, fewer than {contacts} contacts")
    eta = int(neighborhood) if isinstance(neighborhood, str) and neighborhood.isdigit() else 2
    top = hierarchy.levels[-1]
    probe = np.linspace(0, top.n_faces - 1, min(top.n_faces, 20)).astype(int)
    size = float(np.median([len(ring(top.adjacency, int(f), eta)) for f in probe]))
    estimate = size**contacts
    what = (
        f"{contacts} contacts with {eta}-rings of about {size:.0f} faces compare about {estimate:.1e} grasps per step"
    )
    if estimate > MAX_CANDIDATES:
        raise GraspkitError(path, f"{what} (limit {MAX_CANDIDATES:.0e}): use fewer contacts or --neighborhood 1")
    if estimate > WARN_CANDIDATES and log is not None:
        log(f"graspkit: warning: {what}: expect minutes and gigabytes per step")


@dataclass
class Prepared:
    """A mesh ready to search: hierarchy, fingertip masks, problem, and what loading them took."""

    path: str
    model: Mesh
    hierarchy: Hierarchy
    loading: dict[str, Any]
    feas: Feasibility | None
    problem: Problem
    options: dict[str, dict[str, Any]]  # the options each strategy was built with
    settings: Settings

    def tasks(self, restart: int) -> list[tuple[np.ndarray, int]]:
        """The (start, seed) runs of restart `restart`: the initialiser's starts for seed + restart."""
        from graspkit import multilevel

        seed = self.settings.seed + restart
        return [(start, seed) for start in multilevel.starts_for(self.problem, self.settings.contacts, seed)]


def prepare(source: Any, settings: Settings, log: Log | None = None, name: str | None = None) -> Prepared:
    """Everything before the search: checked settings, strategies, hierarchy, fingertip, problem."""
    settings.check()
    strat, used = strategies(settings)
    early = _EarlyFingertip(settings) if _EarlyFingertip.wanted(settings) else None
    try:
        path, model, hierarchy, loading = mesh_and_hierarchy(source, settings, name, on_mesh=early, log=log)
        check_work(path, hierarchy, settings.contacts, settings.neighborhood, log)
        if log is not None and settings.fingertip and len(model.faces) >= LARGE_MESH and loading.get("cache") != "hit":
            log(
                f"graspkit: {path}: checking the fingertip model at {len(model.faces)} faces (python-fcl; cached after)..."
            )
        feas = fingertip_masks(path, model, hierarchy, settings, loading.get("key"), early)
    finally:
        if early is not None:
            early.close()
    return Prepared(path, model, hierarchy, loading, feas, problem(hierarchy, strat, feas), used, settings)


# --------------------------------------------------------------------------- searching


def synthesize(
    source: Any = None,
    settings: Settings | Mapping[str, Any] | None = None,
    *,
    progress: Progress | None = None,
    log: Log | None = None,
    name: str | None = None,
    **changes: Any,
) -> Result:
    """Synthesise grasps on a mesh: the best grasp and every run, best first.

    `source` is anything `load` takes (default: the shipped ``meshes/bean.off``); `settings`
    (default `Settings()`) is updated by keyword `changes`, e.g. ``synthesize(path, reach=0.33,
    restarts=8)``. `progress(done, total, run)` follows the runs (total None under a time
    budget), `log` receives notes and warnings. Bad input or a failing strategy is a
    GraspkitError naming the mesh (or option) and the problem.
    """
    from graspkit import restarts

    settings = Settings.of(settings).replace(**changes)
    source = default_mesh() if source is None else source
    prep = prepare(source, settings, log, name)
    s = settings
    t0 = time.perf_counter()
    done: list[Run] = []

    def step(run: Run) -> None:
        done.append(run)
        if progress is not None:
            progress(len(done), total, run)

    try:
        tasks = [] if s.time_budget is not None else [t for i in range(s.restarts) for t in prep.tasks(i)]
        total = len(tasks) if tasks else None
        if log is not None:
            planned = f"runs for {s.time_budget:g} s" if s.time_budget is not None else f"{len(tasks)} run(s)"
            log(f"graspkit: {prep.path}: {prep.hierarchy.faces_per_level} faces per level; {planned}")
            cached = (prep.loading["cache_note"],) if "cache_note" in prep.loading else ()
            for note in (*prep.model.notes, *prep.hierarchy.notes, *cached):
                log(f"graspkit: note: {note}")
        if log is not None and not hasattr(prep.problem.strategies.quality, "for_level"):
            log(f"graspkit: note: the quality metric {strategy_name(s.quality)!r} has no for_level fast path: "
                "every candidate grasp is scored through its __call__, which can take minutes per run")  # fmt: skip
            prep.problem.on_level = _level_progress(log)
        workers = _workers(s.workers, len(tasks) if tasks else 1 << 30, log)
        if s.time_budget is not None:
            runs = restarts.run_budget(prep.problem, prep.tasks, s.time_budget, workers, step)
        else:
            runs = restarts.run_all(prep.problem, tasks, workers, step)
    except GraspkitError as exc:
        raise _named(exc, prep) from exc
    except Exception as exc:  # a strategy (often a plugin) failed mid-search
        if os.environ.get("GRASPKIT_DEBUG"):
            raise
        raise GraspkitError(
            prep.path,
            f"search failed in a strategy ({_strategy_list(settings)}): {type(exc).__name__}: {exc} "
            "(set GRASPKIT_DEBUG=1 for the traceback)",
        ) from exc
    timings = {**_timings(prep), "search_s": time.perf_counter() - t0}
    return finish(prep, runs, timings, restarts=s.restarts if s.time_budget is None else len(runs))


#: least seconds between two progress lines from within a run (`_level_progress`)
LEVEL_PROGRESS_EVERY = 5.0


def _level_progress(log: Log) -> Callable[[Any], None]:
    """A `Problem.on_level` that says, at most every `LEVEL_PROGRESS_EVERY` seconds, which level a
    run has climbed (for runs too slow to wait for silently: a metric without a fast path)."""
    last = [time.monotonic()]

    def said(record: Any) -> None:
        now = time.monotonic()
        if now - last[0] >= LEVEL_PROGRESS_EVERY:
            last[0] = now
            log(f"graspkit: search: level {record.level} climbed ({record.steps} step(s), Q {record.quality:.4f}, "
                f"{record.seconds:.1f} s)")  # fmt: skip

    return said


def _workers(asked: int, runs: int, log: Log | None) -> int:
    """Processes for the runs: one per core and per run at most (more only add memory), said when capped."""
    from graspkit import restarts

    n = restarts.default_workers(runs)
    if asked and asked <= n:
        return asked
    if asked and log is not None:
        log(
            f"graspkit: note: --workers {asked} capped at {n} (one per core and per run; more processes only add memory)"
        )
    return n


@functools.cache
def default_mesh() -> str:
    """The path of the bean graspkit ships (package data ``graspkit/data/bean.off``), every command's default.

    Read through `importlib.resources`, so it works from a wheel, a zip or a clone; when the
    package is not on a file system the bean is extracted once to a temporary file that lives
    until the interpreter exits.
    """
    resource = importlib.resources.files("graspkit").joinpath("data", "bean.off")
    extracted = contextlib.ExitStack()  # a temporary copy only outside a file system; removed at exit
    atexit.register(extracted.close)
    return os.fspath(extracted.enter_context(importlib.resources.as_file(resource)))


def _strategy_list(settings: Settings) -> str:
    return ", ".join(
        f"{label} {strategy_name(getattr(settings, attr))}"
        for label, attr in (("quality", "quality"), ("reachability", "reachability"),
                            ("neighborhood", "neighborhood"), ("init", "init"))
    )  # fmt: skip


def _named(exc: GraspkitError, prep: Prepared) -> GraspkitError:
    """A strategy's contract fault, named: the strategy, its package and the mesh."""
    from graspkit.plugin import registry
    from graspkit.plugin.contracts import StrategyFault

    if not isinstance(exc, StrategyFault):
        return exc
    chosen = prep.settings.selected().get(exc.group)
    name = strategy_name(chosen)
    source = "an in-process object"
    if isinstance(chosen, str):
        try:
            source = registry.get(exc.group, chosen).source
        except GraspkitError:
            source = "?"
    return GraspkitError(prep.path, f"{exc.group} {name!r} from {source}: {exc.fault}")


def _timings(prep: Prepared) -> dict[str, Any]:
    out: dict[str, Any] = {
        "load_s": prep.loading["load_s"],
        "hierarchy_s": prep.loading["hierarchy_s"],
        "hierarchy_cache": prep.loading["cache"],
    }
    if prep.feas is not None:
        out["collision_s"] = float(sum(prep.feas.seconds))
        out["collision_cache"] = "hit" if prep.feas.cached else "computed"
    return out


def collision_info(feas: Feasibility | None, hierarchy: Hierarchy, model: Mesh) -> dict[str, Any]:
    """Keyword arguments of `result.build` for the fingertip model and the per-grasp clearances."""
    if feas is None:
        return {"collision": {"enabled": False}}
    from graspkit import collision

    info = {
        "enabled": True,
        "finger": feas.finger.describe(model.scale),
        "infeasible_faces_per_level": feas.infeasible_per_level,
        "coarse_rule": "a coarse face is feasible when >= half the area of the level-0 faces 6D-nearest to it is",
        "seconds_per_level": feas.seconds,
    }
    return {"collision": info, "annotate": lambda faces: collision.grasp_report(feas, hierarchy, faces, model.scale)}


def finish(prep: Prepared, runs: list[Run], timings: dict[str, Any], **params: Any) -> Result:
    """The `Result` of runs on a prepared mesh (ranked, annotated, the `graspkit.result/1` document)."""
    from graspkit import result

    doc = result.build(prep.path, prep.model, prep.hierarchy, runs, prep.settings.params(prep.options, **params),
                       timings, **collision_info(prep.feas, prep.hierarchy, prep.model))  # fmt: skip
    return result.Result(doc, prep.settings, prep.model, prep.hierarchy)


# --------------------------------------------------------------------------- baselines


#: the settings a `sample` result records (the rest do not apply to the baseline)
SAMPLED = ("contacts", "mu", "cone_edges", "reach", "alpha", "levels", "quality", "reachability", "seed", "restarts",
           "exhaustive")  # fmt: skip
#: the settings a `close` result records
CLOSED = ("contacts", "mu", "cone_edges", "reach", "alpha", "levels", "top_faces", "init", "options", "quality",
          "reachability", "seed", "restarts")  # fmt: skip


def sample(
    source: Any = None,
    settings: Settings | Mapping[str, Any] | None = None,
    *,
    samples: int = 50_000,
    batches: int = 1,
    log: Log | None = None,
    name: str | None = None,
    **changes: Any,
) -> Result:
    """Sec. V-E's baseline: per batch, the best of `samples` reachable grasps drawn uniformly from
    the mesh's faces a fingertip can reach from outside (L1 quality, centroid reachability; batch i
    uses seed + i)."""
    from graspkit import result
    from graspkit.study import baselines

    s = Settings.of(settings).replace(**changes).check()
    for label, value in (("samples", samples), ("batches", batches)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise GraspkitError(label, f"must be an integer >= 1, got {value!r}")
    path, model, hierarchy, loaded = mesh_and_hierarchy(default_mesh() if source is None else source,
                                                        s.replace(levels=0, cache=False), name)  # fmt: skip
    t1 = time.perf_counter()
    level = hierarchy.levels[0]
    if level.n_faces < s.contacts:
        raise GraspkitError(path, f"mesh has {level.n_faces} faces, fewer than {s.contacts} contacts")
    wrenches = baselines.primitive_wrenches(level.midpoints, level.normals, hierarchy.center, s.mu, s.cone_edges)
    evaluator = baselines.L1Level(wrenches)
    exterior = _exterior(hierarchy)  # a sealed cavity's wall is no contact, as for `synthesize`
    runs, extra = [], []
    for i in range(batches):
        try:
            b = baselines.sample_batch(level, hierarchy.center, s.contacts, s.reach, samples,
                                       np.random.default_rng(s.seed + i), evaluator=evaluator,
                                       exhaustive=s.exhaustive, allowed=exterior)  # fmt: skip
        except ValueError as exc:
            raise GraspkitError(path, str(exc)) from None
        runs.append(baselines.batch_run(b, level, s.seed + i, s.reach, s.alpha))
        extra.append({"batch": i, "draws": b.draws, "reachable": b.size, "exact_evaluations": b.evaluations,
                      "seconds": b.seconds})  # fmt: skip
        if log is not None:
            log(f"  batch {i + 1}/{batches} seed {s.seed + i}: Q {b.quality:.4f}  R {b.reachability:.3f}  "
                f"{b.draws} draws for {b.size} reachable, {b.evaluations} exact hulls, {b.seconds:.1f}s")  # fmt: skip
    t2 = time.perf_counter()
    used = s.replace(levels=0, restarts=batches, quality="l1", reachability="centroid")
    params = used.params(only=SAMPLED, method="sample", samples=samples, batches=batches)
    doc = result.build(path, model, hierarchy, runs, params, {"load_s": loaded["load_s"] + loaded["hierarchy_s"], "search_s": t2 - t1},
                       collision={"enabled": False})  # fmt: skip
    by_seed = {e["batch"] + s.seed: e for e in extra}
    for r in doc["runs"]:
        r["sampling"] = by_seed[r["seed"]]
    doc["draws"] = int(sum(e["draws"] for e in extra))
    return result.Result(doc, s, model, hierarchy)


def close(
    source: Any = None,
    settings: Settings | Mapping[str, Any] | None = None,
    *,
    approach: str = "normal",
    log: Log | None = None,
    name: str | None = None,
    **changes: Any,
) -> Result:
    """Sec. V-F's baseline: close one virtual fingertip per contact along an approach line
    ('normal': the start face's inward normal, 'center': towards the centre of mass); the starts
    are `synthesize`'s top-level starts without the fingertip model."""
    from graspkit import result
    from graspkit.study import baselines

    if approach not in ("normal", "center"):
        raise GraspkitError("approach", f"must be 'normal' or 'center', got {approach!r}")
    s = Settings.of(settings).replace(**changes).replace(fingertip=False).check()
    strat, used = strategies(s.replace(quality="l1", reachability="centroid", neighborhood="adaptive"))
    path, model, hierarchy, loading = mesh_and_hierarchy(default_mesh() if source is None else source, s, name)
    check_work(path, hierarchy, s.contacts, "1")
    prep = Prepared(path, model, hierarchy, loading, None, problem(hierarchy, strat), used, s)
    t1 = time.perf_counter()
    top = hierarchy.levels[-1]
    closer = baselines.Closer(hierarchy.levels[0], hierarchy.center, s.mu, s.cone_edges)
    runs, closings = [], []
    for i in range(s.restarts):
        for start, seed in prep.tasks(i):
            c = closer.close(top.midpoints[start], top.normals[start], approach, s.reach, s.alpha, start)
            runs.append(baselines.closing_run(c, seed, hierarchy.levels[0]))
            closings.append(c)
    t2 = time.perf_counter()
    params = s.replace(quality="l1", reachability="centroid").params(used, only=CLOSED, method="close",
                                                                      approach=approach)  # fmt: skip
    doc = result.build(path, model, hierarchy, runs, params,
                       {"load_s": loading["load_s"] + loading["hierarchy_s"], "search_s": t2 - t1},
                       collision={"enabled": False})  # fmt: skip
    # result.build ranks runs best first (stable); patch in the hit points, which are not face centroids
    order = sorted(range(len(runs)), key=lambda i: -runs[i].objective)
    for r, i in zip(doc["runs"], order, strict=True):
        c = closings[i]
        g = r["grasp"]
        g["points"], g["normals"] = c.points.tolist(), c.normals.tolist()
        g["points_input"] = model.to_input(c.points).tolist()
        g["closing"] = {"hit": c.hit, "origins": c.origins.tolist(), "directions": c.directions.tolist(),
                        "travel": c.travel.tolist(), "notes": c.notes}  # fmt: skip
    doc["grasp"] = doc["runs"][0]["grasp"]
    return result.Result(doc, s, model, hierarchy)


__all__ = [
    "Prepared",
    "check_work",
    "close",
    "collision_info",
    "default_mesh",
    "exterior_masks",
    "fingertip_masks",
    "finish",
    "load",
    "mesh_and_hierarchy",
    "prepare",
    "problem",
    "sample",
    "strategies",
    "synthesize",
]
