"""The `graspkit` command line."""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import typer

from graspkit import __version__, registry
from graspkit.cache import load_hierarchy
from graspkit.errors import GraspkitError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Multilevel contact-level grasp synthesis on triangle meshes (Hang et al., ICRA 2014).",
)

DEFAULT_MESH = Path(__file__).resolve().parent.parent / "meshes" / "bean.off"


def fail(message: str, code: int = 2) -> None:
    typer.echo(f"graspkit: error: {message}", err=True)
    raise typer.Exit(code)


def neighborhood_strategy(value: str) -> Any:
    """'adaptive', an order 1..4 for a fixed ring, or any registered neighbourhood name."""
    name, options = neighborhood_choice(value)
    return registry.create("neighborhood", name, **options)


def neighborhood_choice(value: str) -> tuple[str, dict[str, Any]]:
    """--neighborhood: a digit 1..4 means the fixed ring of that order, anything else a registered name."""
    if value.isdigit():
        eta = int(value)
        if not 1 <= eta <= 4:
            raise GraspkitError("--neighborhood", f"ring order must be 1..4, got {eta}")
        return "ring", {"eta": eta}
    return value, {}


def build_strategies(
    quality: str, reachability: str, neighborhood: str, init: str, opts: list[str], mu: float, edges: int
) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """The four strategies from their names, --mu/--cone-edges (for qualities declaring them) and --opt."""
    nb_name, nb_options = neighborhood_choice(neighborhood)
    selected = {"quality": quality, "reachability": reachability, "neighborhood": nb_name, "initializer": init}
    base = {"quality": {"mu": mu, "edges": edges}, "neighborhood": nb_options}
    return registry.build(selected, opts, base)


def check_output(target: str | None, inputs: tuple[str | None, ...] = ()) -> None:
    """Fail before any work if the JSON target cannot be written, or writing it would destroy
    something: only a new or regular file is replaced, never an input (the mesh) or a directory."""
    import stat

    if target in (None, "-"):
        return
    if target == "":
        raise GraspkitError("--json", "empty path")
    if len(os.path.basename(target)) > 255 or len(os.path.abspath(target)) > 4000:
        raise GraspkitError(target, "file name too long")
    directory = os.path.dirname(os.path.abspath(target)) or "."
    if not os.path.isdir(directory):
        raise GraspkitError(target, "output directory does not exist")
    if not os.access(directory, os.W_OK):
        raise GraspkitError(target, "output directory is not writable")
    try:
        st: os.stat_result | None = os.stat(target)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise GraspkitError(target, f"cannot use as output: {exc.strerror}") from None
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise GraspkitError(target, "exists and is not a regular file; graspkit replaces only regular files")
    for other in inputs:
        if st is not None and other is not None and os.path.exists(other) and os.path.samefile(target, other):
            raise GraspkitError(target, f"is the input {other}; refusing to overwrite it")
    try:  # the atomic write creates a temporary file beside the target: prove that works now
        fd, probe = tempfile.mkstemp(prefix=".graspkit-probe-", dir=directory)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise GraspkitError(target, f"cannot write in {directory}: {exc.strerror}") from None


@app.command()
def run(
    mesh: Path | None = typer.Argument(None, help="OFF, PLY, OBJ or STL mesh (default: the shipped meshes/bean.off)."),
    contacts: int = typer.Option(3, "--contacts", "-m", min=2, help="Number of point contacts m."),
    mu: float = typer.Option(1.0, "--mu", min=0.0, help="Coulomb friction coefficient."),
    cone_edges: int = typer.Option(8, "--cone-edges", min=3, max=64, help="Edges k of the linearised friction cone."),
    reach: float = typer.Option(
        0.5, "--reach", "-r", min=0.0, help="Reachability bound r of Eq. (2), normalised units."
    ),
    alpha: float = typer.Option(4.0, "--alpha", min=0.0, max=100.0, help="Penalty factor alpha of Eq. (2)."),
    levels: int = typer.Option(4, "--levels", min=0, max=20, help="Coarsening steps u of Eq. (3)."),
    top_faces: int = typer.Option(100, "--top-faces", min=4, help="Faces o wanted at the top level (Eq. 3)."),
    neighborhood: str = typer.Option(
        "adaptive", "--neighborhood", help="'adaptive' (eta 1, 2 while not force-closed) or a fixed ring order 1..4."
    ),
    quality: str = typer.Option("l1", "--quality", help="Quality metric (see entry points graspkit.quality)."),
    reachability: str = typer.Option("centroid", "--reachability", help="Reachability model (graspkit.reachability)."),
    init: str = typer.Option("random", "--init", help="Initialiser: 'random', 'kmeans' (Sec. V-F) or a plugin's."),
    opt: list[str] = typer.Option(
        [],
        "--opt",
        metavar="KEY=VALUE",
        help="Strategy option key=value or group.key=value, repeatable (see `graspkit plugins -v`).",
    ),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the first run; run i uses seed + i."),
    restarts: int = typer.Option(
        1, "--restarts", min=1, max=100_000, help="Independent starts; the best is reported first."
    ),
    objective_name: str = typer.Option(
        "feasible",
        "--objective",
        help="'feasible': beam over the levels, level-0 repair, feasible grasps ranked first (default); "
        "'paper': Alg. 1 and Eq. (2) exactly as published (Sec. V).",
    ),
    beam: int = typer.Option(
        3,
        "--beam",
        min=1,
        max=64,
        help="'feasible' objective: grasps kept on the beam's first level, halved per level down.",
    ),
    time_budget: float | None = typer.Option(
        None,
        "--time-budget",
        help="Keep starting runs (seed, seed+1, ...) for this many seconds; overrides --restarts.",
    ),
    workers: int = typer.Option(0, "--workers", min=0, help="Processes for the restarts (0: one per core)."),
    exhaustive: bool = typer.Option(
        False, "--exhaustive", help="Evaluate every candidate exactly (no bound pruning); same grasps, slower."
    ),
    no_cache: bool = typer.Option(
        False, "--no-cache", help="Rebuild the hierarchy instead of reusing the on-disk cache."
    ),
    json_out: str | None = typer.Option(None, "--json", help="Write the result as JSON to PATH ('-' for stdout)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress or summary on stderr/stdout."),
    finger_radius: float | None = typer.Option(
        None, "--finger-radius", help="Fingertip sphere radius, input mesh units (default: 0.05 x the object radius)."
    ),
    finger_length: float = typer.Option(
        0.0,
        "--finger-length",
        help="Capsule length behind the fingertip along the approach, input units (0: a sphere).",
    ),
    no_collision: bool = typer.Option(False, "--no-collision", help="Skip the python-fcl fingertip collision checks."),
    report_dir: str | None = typer.Option(None, "--report", help="Also write a PNG + index.html report into DIR."),
    renderer: str = typer.Option("auto", "--renderer", help="3D renderer: 'auto' (first that works), open3d, osmesa."),
    width: int = typer.Option(800, "--width", min=64, max=8192, help="Report image width in pixels."),
    height: int = typer.Option(600, "--height", min=64, max=8192, help="Report image height in pixels."),
) -> None:
    """Synthesise a force-closed, reachable fingertip grasp on MESH."""
    from graspkit import multilevel, result

    path = str(mesh) if mesh is not None else str(DEFAULT_MESH)
    try:
        check_numbers(mu=mu, reach=reach, alpha=alpha, time_budget=time_budget)
        check_search_options(objective_name, time_budget)
        check_output(json_out, (path,))
        check_report(report_dir, renderer)
        if (
            json_out not in (None, "-")
            and report_dir is not None
            and os.path.abspath(json_out) == os.path.abspath(report_dir)
        ):
            raise GraspkitError(json_out, "--json and --report name the same path")
        check_finger(finger_radius, finger_length)
        built, strategy_options = build_strategies(quality, reachability, neighborhood, init, opt, mu, cone_edges)
        strategies = multilevel.Strategies(
            quality=built["quality"],
            reachability=built["reachability"],
            neighborhood=built["neighborhood"],
            initializer=built["initializer"],
            reach=reach,
            alpha=alpha,
            exhaustive=exhaustive,
            objective=objective_name,
            beam=beam,
        )
        model, hierarchy, loading = load_hierarchy(path, levels, top_faces, use_cache=not no_cache)
        t2 = time.perf_counter()
        if hierarchy.levels[-1].n_faces < contacts:
            raise GraspkitError(
                path, f"top level has {hierarchy.levels[-1].n_faces} faces, fewer than {contacts} contacts"
            )
        check_work(path, hierarchy, contacts, neighborhood, lambda msg: typer.echo(msg, err=True))
        feas = (
            None
            if no_collision
            else fingertip_feasibility(path, model, hierarchy, finger_radius, finger_length, contacts)
        )
        if feas is not None:
            strategies.initializer = feas_initializer(strategies.initializer)
        problem = multilevel.Problem(
            hierarchy,
            strategies,
            allowed=None if feas is None else feas.allowed,
            grasp_filter=None if feas is None else feas.grasp_filter,
        )

        def restart_tasks(i: int) -> list[tuple[Any, int]]:
            return [(start, seed + i) for start in multilevel.starts_for(problem, contacts, seed + i)]

        tasks = [] if time_budget is not None else [t for i in range(restarts) for t in restart_tasks(i)]
        log = (lambda msg: None) if quiet else (lambda msg: typer.echo(msg, err=True))
        planned = f"runs for {time_budget:g} s" if time_budget is not None else f"{len(tasks)} run(s)"
        log(f"graspkit: {path}: {hierarchy.faces_per_level} faces per level; {planned}")
        for note in model.notes + hierarchy.notes + ((loading["cache_note"],) if "cache_note" in loading else ()):
            log(f"graspkit: note: {note}")
        done = [0]
        best: list[Any] = []

        def progress(r: multilevel.Run) -> None:
            done[0] += 1
            best[:] = multilevel.ranked([r, *best], objective_name != "paper")[:1]
            if len(tasks) > 1 or time_budget is not None:
                of = f"/{len(tasks)}" if tasks else ""
                log(
                    f"  run {done[0]}{of} seed {r.seed}: objective {r.objective:.4f}, Q {r.quality:.4f}, "
                    f"R {r.reachability:.3f}{'' if r.feasible else ' (infeasible)'}; best Q {best[0].quality:.4f}"
                )

        try:
            if time_budget is not None:
                n_workers = workers or multilevel.default_workers(1 << 30)
                runs = multilevel.run_budget(problem, restart_tasks, time_budget, n_workers, progress)
            else:
                n_workers = workers or multilevel.default_workers(len(tasks))
                runs = multilevel.run_all(problem, tasks, n_workers, progress)
        except (GraspkitError, KeyboardInterrupt):
            raise
        except Exception as exc:  # a strategy (often a plugin) failed mid-search
            if os.environ.get("GRASPKIT_DEBUG"):
                raise
            if interrupted(exc):  # Ctrl-C inside a C extension's import surfaces as ImportError
                raise KeyboardInterrupt from None
            raise GraspkitError(
                path,
                f"search failed in a strategy (quality {quality}, reachability {reachability}, "
                f"neighborhood {neighborhood}, init {init}): {type(exc).__name__}: {exc} "
                "(set GRASPKIT_DEBUG=1 for the traceback)",
            ) from None
        t3 = time.perf_counter()
    except GraspkitError as exc:
        fail(fault_message(exc, path, {"quality": quality, "reachability": reachability,
                                       "neighborhood": "ring" if neighborhood.isdigit() else neighborhood, "initializer": init}))  # fmt: skip
        return
    params = {
        "contacts": contacts,
        "mu": mu,
        "cone_edges": cone_edges,
        "reach": reach,
        "alpha": alpha,
        "levels": levels,
        "top_faces": top_faces,
        "neighborhood": neighborhood,
        "quality": quality,
        "reachability": reachability,
        "init": init,
        "options": strategy_options,
        "seed": seed,
        "restarts": restarts if time_budget is None else len(runs),
        "objective": objective_name,
        "beam": beam,
        "time_budget": time_budget,
        "exhaustive": exhaustive,
        "version": __version__,
    }
    timings = {"load_s": loading["load_s"], "hierarchy_s": loading["hierarchy_s"], "search_s": t3 - t2}
    timings["hierarchy_cache"] = loading["cache"]
    if feas is not None:
        timings["collision_s"] = float(sum(feas.seconds))
    doc = result.build(path, model, hierarchy, runs, params, timings, **collision_result(feas, hierarchy, model))
    if json_out is not None:
        write_result(doc, json_out)
    if report_dir is not None:
        write_report(doc, hierarchy, report_dir, renderer, width, height, quiet)
    if not quiet:
        g = doc["grasp"]
        out = sys.stderr if json_out == "-" else sys.stdout
        print(
            f"best grasp: Q {g['quality']:.4f}  R {g['reachability']:.3f} (bound {reach})  objective {g['objective']:.4f}  "
            f"force-closed {'yes' if g['force_closed'] else 'no'}  reachable {'yes' if g['reachable'] else 'no'}\n"
            f"faces {g['faces']}  evaluations {doc['evaluations']}  "
            f"time load {timings['load_s']:.2f}s hierarchy {timings['hierarchy_s']:.2f}s search {timings['search_s']:.2f}s",
            file=out,
        )
        if doc["infeasible"]:
            print(f"infeasible: {doc['infeasible']['reason']}", file=out)


_SIGINT_SEEN = [False]


def _on_sigint(signum: int, frame: Any) -> None:
    """Ctrl-C: remember it (a C extension may turn the KeyboardInterrupt into another error), raise."""
    _SIGINT_SEEN[0] = True
    raise KeyboardInterrupt


def interrupted(exc: BaseException) -> bool:
    """Whether a Ctrl-C is behind `exc`: one arrived, or a KeyboardInterrupt is in its chain."""
    if _SIGINT_SEEN[0]:
        return True
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return True
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return False


def write_result(doc: dict[str, Any], target: str) -> None:
    """Write the JSON atomically; a failure (disk full, vanished directory) is the one-line error."""
    from graspkit import result

    try:
        result.write_json(doc, target)
    except OSError as exc:
        fail(f"{target}: cannot write: {exc.strerror or exc}")


def fault_message(exc: GraspkitError, path: str, selected: dict[str, str]) -> str:
    """The one-line error; a strategy's fault names the strategy, its package and the mesh."""
    from graspkit.contracts import StrategyFault

    if not isinstance(exc, StrategyFault) or exc.group not in selected:
        return str(exc)
    name = selected[exc.group]
    try:
        source = registry.get(exc.group, name).source
    except GraspkitError:
        source = "?"
    return f"{path}: {exc.group} {name!r} from {source}: {exc.fault}"


def check_numbers(**values: float) -> None:
    """Fail before any work on an option that is not a finite number (inf and nan pass typer's ranges)."""
    import math

    for name, value in values.items():
        if value is not None and not math.isfinite(value):
            raise GraspkitError(f"--{name.replace('_', '-')}", f"must be a finite number, got {value}")


#: grasps one hill-climbing step may compare (a product of m neighbourhoods): above the first a
#: warning (minutes, gigabytes), above the second a refusal with the estimate
WARN_CANDIDATES, MAX_CANDIDATES = 20_000_000, 200_000_000


def check_work(path: str, hierarchy: Any, contacts: int, neighborhood: str, log: Any = None) -> None:
    """Warn about, or refuse, with the estimate, a contact count whose neighbourhood products are huge.

    Estimate: the median size of a face's widest ring (eta 2 for adaptive, the given order for a
    ring) on the top level, to the power m, is the number of grasps one step compares.
    """
    import numpy as np

    from graspkit.neighborhood import ring

    eta = int(neighborhood) if neighborhood.isdigit() else 2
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


def check_search_options(objective: str, time_budget: float | None) -> None:
    """Fail before any work on an unknown objective or a time budget that is not a positive number."""
    import math

    from graspkit import multilevel

    if objective not in multilevel.OBJECTIVES:
        raise GraspkitError(
            "--objective", f"unknown objective {objective!r}; choose {' or '.join(multilevel.OBJECTIVES)}"
        )
    if time_budget is not None and not (math.isfinite(time_budget) and time_budget > 0):
        raise GraspkitError("--time-budget", f"must be a positive number of seconds, got {time_budget}")


def check_finger(radius: float | None, length: float) -> None:
    """Fail before any work on a fingertip size that is not a positive (length: non-negative) number."""
    import math

    if radius is not None and not (math.isfinite(radius) and radius > 0):
        raise GraspkitError("--finger-radius", f"must be a positive number, got {radius}")
    if not (math.isfinite(length) and length >= 0):
        raise GraspkitError("--finger-length", f"must be a non-negative number, got {length}")


def fingertip_feasibility(
    path: str, model: Any, hierarchy: Any, radius: float | None, length: float, contacts: int
) -> Any:
    """The fingertip model from the options (input units) and its per-level masks; GraspkitError if unusable."""
    from graspkit import collision

    check_finger(radius, length)
    r = collision.DEFAULT_RADIUS if radius is None else radius / model.scale
    if r > 1.0 or length / model.scale > 10.0:
        raise GraspkitError(
            "--finger-radius" if r > 1.0 else "--finger-length",
            f"a fingertip of radius {r * model.scale:.4g} and length {length:.4g} is larger than the object "
            f"(radius {model.scale:.4g}; limits: radius 1x, length 10x the object's radius)",
        )
    feas = collision.level_masks(hierarchy, collision.Fingertip(r, length / model.scale))
    for lv, ok in enumerate(feas.allowed):
        if not ok.any() or (lv == 0 and ok.sum() < contacts):
            raise GraspkitError(
                path,
                f"a fingertip of radius {r * model.scale:.4g} (length {length:.4g}) fits on "
                f"{int(ok.sum())} of {len(ok)} faces of level {lv}: too large for this object "
                "(try a smaller --finger-radius or --no-collision)",
            )
        if ok.sum() < contacts:
            raise GraspkitError(
                path, f"only {int(ok.sum())} faces of level {lv} can take a fingertip, fewer than {contacts} contacts"
            )
    return feas


def feas_initializer(inner: Any) -> Any:
    from graspkit import collision

    return collision.FilteredInitializer(inner)


def collision_result(feas: Any, hierarchy: Any, model: Any) -> dict[str, Any]:
    """Keyword arguments of result.build for the fingertip model and the per-grasp clearances."""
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


def check_report(report_dir: str | None, renderer: str) -> None:
    """Fail before any work on a report directory or renderer name that cannot be used."""
    if report_dir is None:
        return
    from graspkit import render, report

    report.check_out_dir(report_dir)
    if renderer != "auto" and renderer not in render.available():
        raise GraspkitError(
            "--renderer", f"unknown renderer {renderer!r}; available: auto, {', '.join(render.available())}"
        )


def write_report(
    doc: dict[str, Any], hierarchy: Any, out: str, renderer: str, width: int, height: int, quiet: bool
) -> None:
    """Write the PNG report; a GraspkitError becomes the one-line error and exit code 2."""
    from graspkit import report

    log = (lambda msg: None) if quiet else (lambda msg: typer.echo(msg, err=True))
    try:
        rep = report.write(doc, hierarchy, out, renderer, width, height, log)
    except GraspkitError as exc:
        fail(str(exc))
        return
    except OSError as exc:  # disk full, directory removed meanwhile: nothing was published
        fail(f"{out}: cannot write the report: {exc.strerror or exc}")
        return
    if rep.missing and quiet:
        typer.echo(f"graspkit: report: {rep.missing}", err=True)
    log(f"graspkit: report: wrote {len(rep.files)} files to {out} (open {os.path.join(out, 'index.html')})")


@app.command("report")
def report_cmd(
    result_json: Path = typer.Argument(..., help="A result written by `graspkit run --json`."),
    out: str = typer.Option(..., "--out", "-o", help="Directory for the PNGs and index.html (created if missing)."),
    renderer: str = typer.Option("auto", "--renderer", help="3D renderer: 'auto' (first that works), open3d, osmesa."),
    width: int = typer.Option(800, "--width", min=64, max=8192, help="Image width in pixels."),
    height: int = typer.Option(600, "--height", min=64, max=8192, help="Image height in pixels."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Only errors and warnings on stderr."),
) -> None:
    """Render the off-screen PNG report of a saved result (re-loads its mesh, rebuilds the hierarchy)."""
    from graspkit import report

    try:
        check_report(out, renderer)
        doc = report.load_result(str(result_json))
        _, hierarchy = report.rebuild(doc, str(result_json))
    except GraspkitError as exc:
        fail(str(exc))
        return
    write_report(doc, hierarchy, out, renderer, width, height, quiet)


@app.command()
def plugins(
    verbose: bool = typer.Option(False, "--verbose", "-v", help="Also show entry points and options."),
) -> None:
    """List every registered strategy per group, with its package, version and description."""
    from graspkit import render

    for line in registry.listing(verbose):
        typer.echo(line)
    typer.echo("renderer (entry point group graspkit.renderer):")
    for name, value in render.available().items():
        typer.echo(f"  {name:<14} {value}")
    bad = registry.broken()
    if bad:
        typer.echo(f"{len(bad)} broken plugin(s): " + ", ".join(f"{e.group} {e.name!r} ({e.source})" for e in bad))


@app.command()
def sample(
    mesh: Path | None = typer.Argument(None, help="OFF, PLY, OBJ or STL mesh (default: the shipped meshes/bean.off)."),
    contacts: int = typer.Option(3, "--contacts", "-m", min=2, help="Number of point contacts m."),
    mu: float = typer.Option(1.0, "--mu", min=0.0, help="Coulomb friction coefficient."),
    cone_edges: int = typer.Option(8, "--cone-edges", min=3, max=64, help="Edges k of the linearised friction cone."),
    reach: float = typer.Option(
        0.5, "--reach", "-r", min=0.0, help="Reachability bound r: only grasps with R <= r are kept."
    ),
    alpha: float = typer.Option(4.0, "--alpha", min=0.0, help="Penalty factor alpha of Eq. (2) (reported objective)."),
    samples: int = typer.Option(50_000, "--samples", "-n", min=1, help="Reachable grasps per batch N."),
    batches: int = typer.Option(1, "--batches", min=1, help="Independent batches; batch i uses seed + i."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the first batch."),
    exhaustive: bool = typer.Option(
        False, "--exhaustive", help="Compute every hull (no bound pruning); same grasps, slower."
    ),
    json_out: str | None = typer.Option(None, "--json", help="Write the result as JSON to PATH ('-' for stdout)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress or summary."),
) -> None:
    """Sec. V-E baseline: best of N reachable grasps drawn uniformly from MESH's faces, per batch."""
    import numpy as np

    from graspkit import baselines, result
    from graspkit import hierarchy as hier
    from graspkit import mesh as meshmod

    path = str(mesh) if mesh is not None else str(DEFAULT_MESH)
    log = (lambda msg: None) if quiet else (lambda msg: typer.echo(msg, err=True))
    try:
        check_output(json_out, (path,))
        t0 = time.perf_counter()
        model = meshmod.load(path)
        hierarchy = hier.build(model, 0)
        t1 = time.perf_counter()
        level = hierarchy.levels[0]
        if level.n_faces < contacts:
            raise GraspkitError(path, f"mesh has {level.n_faces} faces, fewer than {contacts} contacts")
        evaluator = baselines.L1Level(
            baselines.primitive_wrenches(level.midpoints, level.normals, hierarchy.center, mu, cone_edges)
        )
        runs, extra = [], []
        for i in range(batches):
            try:
                b = baselines.sample_batch(level, hierarchy.center, contacts, reach, samples, np.random.default_rng(seed + i),
                                           evaluator=evaluator, exhaustive=exhaustive)  # fmt: skip
            except ValueError as exc:
                raise GraspkitError(path, str(exc)) from None
            runs.append(baselines.batch_run(b, level, seed + i, reach, alpha))
            extra.append(
                {
                    "batch": i,
                    "draws": b.draws,
                    "reachable": b.size,
                    "exact_evaluations": b.evaluations,
                    "seconds": b.seconds,
                }
            )
            log(f"  batch {i + 1}/{batches} seed {seed + i}: Q {b.quality:.4f}  R {b.reachability:.3f}  "
                f"{b.draws} draws for {b.size} reachable, {b.evaluations} exact hulls, {b.seconds:.1f}s")  # fmt: skip
        t2 = time.perf_counter()
    except GraspkitError as exc:
        fail(str(exc))
        return
    params = {"method": "sample", "contacts": contacts, "mu": mu, "cone_edges": cone_edges, "reach": reach, "alpha": alpha,
              "levels": 0, "samples": samples, "batches": batches, "quality": "l1", "reachability": "centroid",
              "seed": seed, "restarts": batches, "exhaustive": exhaustive, "version": __version__}  # fmt: skip
    doc = result.build(
        path, model, hierarchy, runs, params, {"load_s": t1 - t0, "search_s": t2 - t1}, collision={"enabled": False}
    )
    by_seed = {e["batch"] + seed: e for e in extra}
    for r in doc["runs"]:
        r["sampling"] = by_seed[r["seed"]]
    doc["draws"] = int(sum(e["draws"] for e in extra))
    if json_out is not None:
        write_result(doc, json_out)
    if not quiet:
        g = doc["grasp"]
        print(f"best sampled grasp: Q {g['quality']:.4f}  R {g['reachability']:.3f} (bound {reach})  "
              f"force-closed {'yes' if g['force_closed'] else 'no'}\nfaces {g['faces']}  draws {doc['draws']}  "
              f"exact hulls {doc['evaluations']}  time {t2 - t1:.2f}s", file=sys.stderr if json_out == "-" else sys.stdout)  # fmt: skip


@app.command()
def close(
    mesh: Path | None = typer.Argument(None, help="OFF, PLY, OBJ or STL mesh (default: the shipped meshes/bean.off)."),
    contacts: int = typer.Option(3, "--contacts", "-m", min=2, help="Number of point contacts m."),
    mu: float = typer.Option(1.0, "--mu", min=0.0, help="Coulomb friction coefficient."),
    cone_edges: int = typer.Option(8, "--cone-edges", min=3, max=64, help="Edges k of the linearised friction cone."),
    reach: float = typer.Option(0.5, "--reach", "-r", min=0.0, help="Reachability bound r (reported objective)."),
    alpha: float = typer.Option(4.0, "--alpha", min=0.0, max=100.0, help="Penalty factor alpha of Eq. (2)."),
    levels: int = typer.Option(
        4, "--levels", min=0, help="Coarsening steps u (the starts are top-level faces, as in `run`)."
    ),
    top_faces: int = typer.Option(100, "--top-faces", min=4, help="Faces o wanted at the top level (Eq. 3)."),
    init: str = typer.Option("random", "--init", help="Initialiser of the starts: 'random', 'kmeans' or a plugin's."),
    opt: list[str] = typer.Option([], "--opt", metavar="KEY=VALUE", help="Strategy option, repeatable (as in `run`)."),
    approach: str = typer.Option(
        "normal",
        "--approach",
        help="Approach line: 'normal' (start face's inward normal) or 'center' (towards the centre of mass).",
    ),
    seed: int = typer.Option(
        0, "--seed", min=0, help="Seed of the first start set; run i uses seed + i (as in `run`)."
    ),
    restarts: int = typer.Option(1, "--restarts", min=1, help="Start sets, as `run --restarts`."),
    json_out: str | None = typer.Option(None, "--json", help="Write the result as JSON to PATH ('-' for stdout)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress or summary."),
) -> None:
    """Sec. V-F baseline: close one virtual fingertip per contact along an approach line onto MESH.

    The starts are exactly `run`'s with --no-collision and the same options (top-level faces of the
    initialiser); each fingertip starts outside the object and stops at the first hit.
    """
    from graspkit import baselines, multilevel, result
    from graspkit import hierarchy as hier
    from graspkit import mesh as meshmod

    path = str(mesh) if mesh is not None else str(DEFAULT_MESH)
    try:
        check_output(json_out, (path,))
        if approach not in ("normal", "center"):
            raise GraspkitError("--approach", f"must be 'normal' or 'center', got {approach!r}")
        built, strategy_options = build_strategies("l1", "centroid", "adaptive", init, opt, mu, cone_edges)
        strategies = multilevel.Strategies(built["quality"], built["reachability"], built["neighborhood"],
                                           built["initializer"], reach=reach, alpha=alpha)  # fmt: skip
        t0 = time.perf_counter()
        model = meshmod.load(path)
        hierarchy = hier.build(model, levels, top_faces)
        t1 = time.perf_counter()
        if hierarchy.levels[-1].n_faces < contacts:
            raise GraspkitError(
                path, f"top level has {hierarchy.levels[-1].n_faces} faces, fewer than {contacts} contacts"
            )
        problem = multilevel.Problem(hierarchy, strategies)
        top = hierarchy.levels[-1]
        closer = baselines.Closer(hierarchy.levels[0], hierarchy.center, mu, cone_edges)
        runs, closings = [], []
        for i in range(restarts):
            for start in multilevel.starts_for(problem, contacts, seed + i):
                c = closer.close(top.midpoints[start], top.normals[start], approach, reach, alpha, start)
                runs.append(baselines.closing_run(c, seed + i, hierarchy.levels[0]))
                closings.append(c)
        t2 = time.perf_counter()
    except GraspkitError as exc:
        fail(str(exc))
        return
    params = {"method": "close", "approach": approach, "contacts": contacts, "mu": mu, "cone_edges": cone_edges,
              "reach": reach, "alpha": alpha, "levels": levels, "top_faces": top_faces, "init": init,
              "options": strategy_options, "quality": "l1", "reachability": "centroid", "seed": seed,
              "restarts": restarts, "version": __version__}  # fmt: skip
    doc = result.build(
        path, model, hierarchy, runs, params, {"load_s": t1 - t0, "search_s": t2 - t1}, collision={"enabled": False}
    )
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
    if json_out is not None:
        write_result(doc, json_out)
    if not quiet:
        g = doc["grasp"]
        print(f"best closed grasp of {len(runs)}: Q {g['quality']:.4f}  R {g['reachability']:.3f} (bound {reach})  "
              f"objective {g['objective']:.4f}  force-closed {'yes' if g['force_closed'] else 'no'}\nfaces {g['faces']}",
              file=sys.stderr if json_out == "-" else sys.stdout)  # fmt: skip


@app.command()
def experiment(
    name: str = typer.Argument(
        ...,
        help="levels, neighbors, complexity, neighborhood, sampling, heuristic, contacts (Sec. V); "
        "feasibility, best-known, anytime (graspkit's default run).",
    ),
    meshes: list[Path] = typer.Argument(..., help="One or more meshes."),
    runs: int = typer.Option(
        100, "--runs", min=1, help="Runs per mesh and setting (heuristic: kmeans start sets of 20)."
    ),
    out: str = typer.Option("experiments", "--out", "-o", help="Directory for NAME.csv, NAME.json and the PNGs."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of run 0; run i uses seed + i."),
    levels: str | None = typer.Option(
        None,
        "--levels",
        help="Coarsening steps: a comma list for `levels` (default 0,1,2,3,4,6,8,10), else one number (default 4; `neighbors` 10).",
    ),
    top_faces: int = typer.Option(100, "--top-faces", min=4, help="Faces o wanted at the top level."),
    samples: int = typer.Option(50_000, "--samples", min=1, help="`sampling`: reachable grasps per batch."),
    contacts: str | None = typer.Option(None, "--contacts", help="`contacts`: comma list of m (default 3,4,5)."),
    restarts: int = typer.Option(64, "--restarts", min=1, help="`best-known`: restarts of its many-restart method."),
    workers: int = typer.Option(0, "--workers", min=0, help="Processes (0: one per core)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
) -> None:
    """Run (or resume from OUT/NAME.csv) one of the paper's experiments of Sec. V, or one of graspkit's
    own (feasibility, best-known, anytime; --runs: seeds per setting), and plot it."""
    from graspkit import experiments, multilevel
    from graspkit import mesh as meshmod

    try:

        def ints(flag: str, value: str | None) -> list[int] | None:
            if value is None:
                return None
            try:
                vals = [int(v) for v in value.split(",") if v.strip()]
            except ValueError:
                raise GraspkitError(flag, f"expected comma-separated integers, got {value!r}") from None
            if not vals or min(vals) < 0:
                raise GraspkitError(flag, f"expected non-negative integers, got {value!r}")
            return vals

        if name not in experiments.EXPERIMENTS:
            raise GraspkitError(name, f"unknown experiment; choose one of {', '.join(experiments.EXPERIMENTS)}")
        lv, ms = ints("--levels", levels), ints("--contacts", contacts)
        if ms is not None and min(ms) < 2:
            raise GraspkitError("--contacts", "need at least 2 contacts")
        if os.path.exists(out) and not os.path.isdir(out):
            raise GraspkitError(out, "output exists and is not a directory")
        for m in meshes:
            meshmod.load(str(m))  # fail before any work on a bad mesh
        cfg = experiments.Config(runs=runs, seed=seed, levels=lv, top_faces=top_faces, samples=samples, contacts=ms, restarts=restarts,
                                 workers=workers or multilevel.default_workers(2))  # fmt: skip
        summary = experiments.run_experiment(name, [str(m) for m in meshes], cfg, out, progress=not quiet)
    except GraspkitError as exc:
        fail(str(exc))
        return
    if not quiet:
        typer.echo(f"graspkit: {name}: {summary['rows']} rows in {os.path.join(out, name + '.csv')}; "
                   f"summary {name}.json; plots {', '.join(summary['plots'])}", err=True)  # fmt: skip


@app.command()
def view(
    target: Path | None = typer.Argument(
        None, help="A mesh (OFF, PLY, OBJ, STL; searched at once) or a result JSON (default: meshes/bean.off)."
    ),
    contacts: int | None = typer.Option(
        None, "--contacts", "-m", min=2, help="Contacts m (default: the result's, or 3)."
    ),
    mu: float | None = typer.Option(
        None, "--mu", min=0.0, help="Friction coefficient (default: the result's, or 1.0)."
    ),
    reach: float | None = typer.Option(
        None, "--reach", "-r", min=0.0, help="Reachability bound r (default: the result's, or 0.5)."
    ),
    seed: int | None = typer.Option(
        None, "--seed", min=0, help="Seed of the panel's search (default: the result's, or 0)."
    ),
    restarts: int | None = typer.Option(None, "--restarts", min=1, help="Restarts of the panel's search."),
    collision: bool | None = typer.Option(
        None, "--collision/--no-collision", help="Fingertip collision check (default: the result's, or on)."
    ),
    levels: int | None = typer.Option(None, "--levels", min=0, max=20, help="Coarsening steps for a mesh (default 4)."),
    top_faces: int | None = typer.Option(
        None, "--top-faces", min=4, help="Faces wanted at the top, for a mesh (default 100)."
    ),
    screenshot: str | None = typer.Option(
        None, "--screenshot", help="Render the window once into this PNG and exit (for docs and tests)."
    ),
    width: int = typer.Option(1280, "--width", min=320, max=8192, help="Window width in pixels."),
    height: int = typer.Option(860, "--height", min=240, max=8192, help="Window height in pixels."),
) -> None:
    """Interactive Open3D window: the grasp, its runs, levels and search path; move contacts, climb, search."""
    from graspkit import viewer

    given = {"contacts": contacts, "mu": mu, "reach": reach, "seed": seed, "restarts": restarts, "fingertip": collision}
    try:
        viewer.main(
            str(target) if target is not None else str(DEFAULT_MESH),
            overrides={k: v for k, v in given.items() if v is not None},
            levels=levels,
            top_faces=top_faces,
            screenshot=screenshot,
            width=width,
            height=height,
        )
    except GraspkitError as exc:
        fail(str(exc))


@app.command()
def version() -> None:
    """Print graspkit's version."""
    typer.echo(__version__)


def _click_exceptions() -> tuple[tuple[type[Exception], ...], tuple[type[BaseException], ...]]:
    """Usage-error and abort classes of the click typer runs on (typer >= 0.24 vendors its own)."""
    import click

    usage: list[type[Exception]] = [click.exceptions.UsageError]
    abort: list[type[BaseException]] = [click.exceptions.Abort]
    try:
        from typer._click import exceptions as vendored

        usage.append(vendored.UsageError)
        abort.append(typer.Abort)
    except ImportError:
        pass
    return tuple(usage), tuple(abort)


def main() -> None:
    """Entry point: every usage error is one line on stderr and exit code 2 (not click's usage box)."""
    import signal

    signal.signal(signal.SIGINT, _on_sigint)
    usage, abort = _click_exceptions()
    try:
        code = app(standalone_mode=False)
    except usage as exc:
        if type(exc).__name__ == "NoArgsIsHelpError":  # bare `graspkit`: the help was wanted
            typer.echo(exc.ctx.get_help() if exc.ctx is not None else "", err=True)
            sys.exit(2)
        where = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
        typer.echo(f"graspkit: error: {' '.join(exc.format_message().split())}{where}", err=True)
        sys.exit(2)
    except (KeyboardInterrupt, *abort):
        typer.echo("graspkit: interrupted", err=True)
        sys.exit(130)
    sys.exit(code if isinstance(code, int) else 0)
