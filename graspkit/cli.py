"""The `graspkit` command line."""

from __future__ import annotations

import os
import sys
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


def check_output(target: str | None) -> None:
    """Fail before any work if the JSON target cannot be written."""
    if target in (None, "-"):
        return
    directory = os.path.dirname(os.path.abspath(target)) or "."
    if not os.path.isdir(directory):
        raise GraspkitError(target, "output directory does not exist")
    if not os.access(directory, os.W_OK):
        raise GraspkitError(target, "output directory is not writable")


@app.command()
def run(
    mesh: Path | None = typer.Argument(None, help="OFF, PLY, OBJ or STL mesh (default: the shipped meshes/bean.off)."),
    contacts: int = typer.Option(3, "--contacts", "-m", min=2, help="Number of point contacts m."),
    mu: float = typer.Option(1.0, "--mu", min=0.0, help="Coulomb friction coefficient."),
    cone_edges: int = typer.Option(8, "--cone-edges", min=3, help="Edges k of the linearised friction cone."),
    reach: float = typer.Option(
        0.5, "--reach", "-r", min=0.0, help="Reachability bound r of Eq. (2), normalised units."
    ),
    alpha: float = typer.Option(4.0, "--alpha", min=0.0, help="Penalty factor alpha of Eq. (2)."),
    levels: int = typer.Option(4, "--levels", min=0, help="Coarsening steps u of Eq. (3)."),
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
    seed: int = typer.Option(0, "--seed", help="Seed of the first run; run i uses seed + i."),
    restarts: int = typer.Option(1, "--restarts", min=1, help="Independent starts; the best is reported first."),
    workers: int = typer.Option(0, "--workers", min=0, help="Processes for the restarts (0: one per core)."),
    exhaustive: bool = typer.Option(
        False, "--exhaustive", help="Evaluate every candidate exactly (no bound pruning); same grasps, slower."
    ),
    no_cache: bool = typer.Option(False, "--no-cache", help="Rebuild the hierarchy instead of reusing the on-disk cache."),
    json_out: str | None = typer.Option(None, "--json", help="Write the result as JSON to PATH ('-' for stdout)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress or summary on stderr/stdout."),
    finger_radius: float | None = typer.Option(
        None, "--finger-radius", help="Fingertip sphere radius, input mesh units (default: 0.05 x the object radius)."
    ),
    finger_length: float = typer.Option(
        0.0, "--finger-length", help="Capsule length behind the fingertip along the approach, input units (0: a sphere)."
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
        check_output(json_out)
        check_report(report_dir, renderer)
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
        )
        model, hierarchy, loading = load_hierarchy(path, levels, top_faces, use_cache=not no_cache)
        t2 = time.perf_counter()
        if hierarchy.levels[-1].n_faces < contacts:
            raise GraspkitError(
                path, f"top level has {hierarchy.levels[-1].n_faces} faces, fewer than {contacts} contacts"
            )
        feas = None if no_collision else fingertip_feasibility(path, model, hierarchy, finger_radius, finger_length, contacts)
        if feas is not None:
            strategies.initializer = feas_initializer(strategies.initializer)
        problem = multilevel.Problem(
            hierarchy,
            strategies,
            allowed=None if feas is None else feas.allowed,
            grasp_filter=None if feas is None else feas.grasp_filter,
        )
        tasks = []
        for i in range(restarts):
            for start in multilevel.starts_for(problem, contacts, seed + i):
                tasks.append((start, seed + i))
        log = (lambda msg: None) if quiet else (lambda msg: typer.echo(msg, err=True))
        log(f"graspkit: {path}: {hierarchy.faces_per_level} faces per level; {len(tasks)} run(s)")
        for note in model.notes + hierarchy.notes:
            log(f"graspkit: note: {note}")
        done = [0]

        def progress(r: multilevel.Run) -> None:
            done[0] += 1
            if len(tasks) > 1:
                log(
                    f"  run {done[0]}/{len(tasks)} seed {r.seed}: objective {r.objective:.4f}, Q {r.quality:.4f}, R {r.reachability:.3f}"
                )

        n_workers = workers or multilevel.default_workers(len(tasks))
        runs = multilevel.run_all(problem, tasks, n_workers, progress)
        t3 = time.perf_counter()
    except GraspkitError as exc:
        fail(str(exc))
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
        "restarts": restarts,
        "exhaustive": exhaustive,
        "version": __version__,
    }
    timings = {"load_s": loading["load_s"], "hierarchy_s": loading["hierarchy_s"], "search_s": t3 - t2}
    timings["hierarchy_cache"] = loading["cache"]
    if feas is not None:
        timings["collision_s"] = float(sum(feas.seconds))
    doc = result.build(path, model, hierarchy, runs, params, timings, **collision_result(feas, hierarchy, model))
    if json_out is not None:
        result.write_json(doc, json_out)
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


def write_report(doc: dict[str, Any], hierarchy: Any, out: str, renderer: str, width: int, height: int, quiet: bool) -> None:
    """Write the PNG report; a GraspkitError becomes the one-line error and exit code 2."""
    from graspkit import report

    log = (lambda msg: None) if quiet else (lambda msg: typer.echo(msg, err=True))
    try:
        rep = report.write(doc, hierarchy, out, renderer, width, height, log)
    except GraspkitError as exc:
        fail(str(exc))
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
    for line in registry.listing(verbose):
        typer.echo(line)
    bad = registry.broken()
    if bad:
        typer.echo(f"{len(bad)} broken plugin(s): " + ", ".join(f"{e.group} {e.name!r} ({e.source})" for e in bad))


@app.command()
def version() -> None:
    """Print graspkit's version."""
    typer.echo(__version__)


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:
        typer.echo("graspkit: interrupted", err=True)
        sys.exit(130)
