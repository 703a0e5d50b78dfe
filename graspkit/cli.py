"""The `graspkit` command line."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Any

import typer

from graspkit import __version__, registry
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
    if value.isdigit():
        eta = int(value)
        if not 1 <= eta <= 4:
            raise GraspkitError("--neighborhood", f"ring order must be 1..4, got {eta}")
        return registry.create("neighborhood", "ring", eta=eta)
    return registry.create("neighborhood", value)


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
    mesh: Path | None = typer.Argument(None, help="OFF, PLY, OBJ or STL mesh [default: the shipped meshes/bean.off]."),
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
    init: str = typer.Option("random", "--init", help="Initialiser (graspkit.initializer)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the first run; run i uses seed + i."),
    restarts: int = typer.Option(1, "--restarts", min=1, help="Independent starts; the best is reported first."),
    workers: int = typer.Option(0, "--workers", min=0, help="Processes for the restarts [default 0: one per core]."),
    exhaustive: bool = typer.Option(
        False, "--exhaustive", help="Evaluate every candidate exactly (no bound pruning); same grasps, slower."
    ),
    json_out: str | None = typer.Option(None, "--json", help="Write the result as JSON to PATH ('-' for stdout)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress or summary on stderr/stdout."),
) -> None:
    """Synthesise a force-closed, reachable fingertip grasp on MESH."""
    from graspkit import hierarchy as hier
    from graspkit import mesh as meshmod
    from graspkit import multilevel, result

    path = str(mesh) if mesh is not None else str(DEFAULT_MESH)
    try:
        check_output(json_out)
        strategies = multilevel.Strategies(
            quality=registry.create("quality", quality, mu=mu, edges=cone_edges),
            reachability=registry.create("reachability", reachability),
            neighborhood=neighborhood_strategy(neighborhood),
            initializer=registry.create("initializer", init),
            reach=reach,
            alpha=alpha,
            exhaustive=exhaustive,
        )
        t0 = time.perf_counter()
        model = meshmod.load(path)
        t1 = time.perf_counter()
        hierarchy = hier.build(model, levels, top_faces)
        t2 = time.perf_counter()
        if hierarchy.levels[-1].n_faces < contacts:
            raise GraspkitError(
                path, f"top level has {hierarchy.levels[-1].n_faces} faces, fewer than {contacts} contacts"
            )
        problem = multilevel.Problem(hierarchy, strategies)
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
        "seed": seed,
        "restarts": restarts,
        "exhaustive": exhaustive,
        "version": __version__,
    }
    timings = {"load_s": t1 - t0, "hierarchy_s": t2 - t1, "search_s": t3 - t2}
    doc = result.build(path, model, hierarchy, runs, params, timings)
    if json_out is not None:
        result.write_json(doc, json_out)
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
