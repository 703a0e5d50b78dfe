"""The `graspkit` command line: thin callers of the Python facade (`graspkit.api`).

Every option is declared once below (its flag, range and help) and maps to one `Settings` field,
so `run`, `sample`, `close`, `view` and `batch` share names, defaults and checks. Heavy libraries
are imported by the commands that use them, so `graspkit --help` starts fast.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from graspkit.errors import GraspkitError
from graspkit.settings import Settings

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Multilevel contact-level grasp synthesis on triangle meshes (Hang et al., ICRA 2014).",
)

D = Settings()

# --------------------------------------------------------------------------- options, declared once

MeshArg = Annotated[
    Path | None, typer.Argument(help="OFF, PLY, OBJ or STL mesh (default: the shipped meshes/bean.off).")
]
Contacts = Annotated[int, typer.Option("--contacts", "-m", min=2, help="Number of point contacts m.")]
Mu = Annotated[float, typer.Option("--mu", min=0.0, help="Coulomb friction coefficient.")]
ConeEdges = Annotated[int, typer.Option("--cone-edges", min=3, max=64, help="Edges k of the linearised friction cone.")]
Reach = Annotated[
    float, typer.Option("--reach", "-r", min=0.0, help="Reachability bound r of Eq. (2), normalised units.")
]
Alpha = Annotated[float, typer.Option("--alpha", min=0.0, max=100.0, help="Penalty factor alpha of Eq. (2).")]
Levels = Annotated[int, typer.Option("--levels", min=0, max=20, help="Coarsening steps u of Eq. (3).")]
TopFaces = Annotated[int, typer.Option("--top-faces", min=4, help="Faces o wanted at the top level (Eq. 3).")]
Neighborhood = Annotated[
    str,
    typer.Option(
        "--neighborhood", help="'adaptive' (eta 1, 2 while not force-closed), a fixed ring order 1..4, or a plugin."
    ),
]
Quality = Annotated[str, typer.Option("--quality", help="Quality metric (see `graspkit plugins`).")]
Reachability = Annotated[str, typer.Option("--reachability", help="Reachability model (see `graspkit plugins`).")]
Init = Annotated[str, typer.Option("--init", help="Initialiser: 'random', 'kmeans' (Sec. V-F) or a plugin's.")]
Opt = Annotated[
    list[str],
    typer.Option(
        "--opt",
        metavar="KEY=VALUE",
        help="Strategy option key=value or group.key=value, repeatable (see `graspkit plugins -v`).",
    ),
]
Seed = Annotated[int, typer.Option("--seed", min=0, help="Seed of the first run; run i uses seed + i.")]
Restarts = Annotated[
    int, typer.Option("--restarts", min=1, max=100_000, help="Independent starts; the best is reported first.")
]
Objective = Annotated[
    str,
    typer.Option(
        "--objective",
        help="'feasible': beam over the levels, level-0 repair, feasible grasps ranked first (default); "
        "'paper': Alg. 1 and Eq. (2) exactly as published (Sec. V).",
    ),
]
Beam = Annotated[
    int,
    typer.Option(
        "--beam", min=1, max=64, help="'feasible' objective: grasps kept on the beam's first level, halved per level."
    ),
]
TimeBudget = Annotated[
    float | None,
    typer.Option(
        "--time-budget", help="Keep starting runs (seed, seed+1, ...) for this many seconds; overrides --restarts."
    ),
]
Workers = Annotated[int, typer.Option("--workers", min=0, help="Processes for the runs (0: one per core).")]
Exhaustive = Annotated[
    bool, typer.Option("--exhaustive", help="Evaluate every candidate exactly (no bound pruning); same grasps, slower.")
]
NoCache = Annotated[
    bool, typer.Option("--no-cache", help="Rebuild the hierarchy instead of reusing the on-disk cache.")
]
JsonOut = Annotated[str | None, typer.Option("--json", help="Write the result as JSON to PATH ('-' for stdout).")]
Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="No progress or summary.")]
FingerRadius = Annotated[
    float | None,
    typer.Option(
        "--finger-radius", help="Fingertip sphere radius, input mesh units (default: 0.05 x the object radius)."
    ),
]
FingerLength = Annotated[
    float,
    typer.Option(
        "--finger-length", help="Capsule length behind the fingertip along the approach, input units (0: a sphere)."
    ),
]
NoCollision = Annotated[bool, typer.Option("--no-collision", help="Skip the python-fcl fingertip collision checks.")]
ReportDir = Annotated[str | None, typer.Option("--report", help="Also write a PNG + index.html report into DIR.")]
Renderer = Annotated[
    str, typer.Option("--renderer", help="3D renderer: 'auto' (first that works), open3d, osmesa, plugins.")
]
Width = Annotated[int, typer.Option("--width", min=64, max=8192, help="Image width in pixels.")]
Height = Annotated[int, typer.Option("--height", min=64, max=8192, help="Image height in pixels.")]


def fail(message: str, code: int = 2) -> None:
    typer.echo(f"graspkit: error: {message}", err=True)
    raise typer.Exit(code)


def echo_err(msg: str) -> None:
    typer.echo(msg, err=True)


def settings_from(opt: list[str] | None = None, *, no_collision: bool = False, no_cache: bool = False,
                  **values: Any) -> Settings:  # fmt: skip
    """The `Settings` of a command's options (``--opt`` pairs parsed for the chosen strategies), checked."""
    s = Settings(**values, fingertip=not no_collision, cache=not no_cache).check()
    if opt:
        from graspkit.plugin import registry

        selected = {g: n for g, n in s.selected().items() if isinstance(n, str)}
        for group, name in selected.items():
            registry.get(group, name).load()  # an unknown strategy is named before its options
        s = s.replace(options=registry.parse_opts(opt, selected))
    return s


# --------------------------------------------------------------------------- run


@app.command()
def run(
    mesh: MeshArg = None,
    contacts: Contacts = D.contacts,
    mu: Mu = D.mu,
    cone_edges: ConeEdges = D.cone_edges,
    reach: Reach = D.reach,
    alpha: Alpha = D.alpha,
    levels: Levels = D.levels,
    top_faces: TopFaces = D.top_faces,
    neighborhood: Neighborhood = D.neighborhood,
    quality: Quality = D.quality,
    reachability: Reachability = D.reachability,
    init: Init = D.init,
    opt: Opt = [],  # noqa: B006 (typer reads the default; never mutated)
    seed: Seed = D.seed,
    restarts: Restarts = D.restarts,
    objective: Objective = D.objective,
    beam: Beam = D.beam,
    time_budget: TimeBudget = D.time_budget,
    workers: Workers = D.workers,
    exhaustive: Exhaustive = D.exhaustive,
    no_cache: NoCache = False,
    json_out: JsonOut = None,
    quiet: Quiet = False,
    finger_radius: FingerRadius = D.finger_radius,
    finger_length: FingerLength = D.finger_length,
    no_collision: NoCollision = False,
    report_dir: ReportDir = None,
    renderer: Renderer = "auto",
    width: Width = 800,
    height: Height = 600,
) -> None:
    """Synthesise a force-closed, reachable fingertip grasp on MESH."""
    from graspkit import api
    from graspkit.files import check_output

    path = str(mesh) if mesh is not None else api.default_mesh()
    log = (lambda msg: None) if quiet else echo_err
    values = {k: v for k, v in locals().items() if k in Settings.__dataclass_fields__}
    try:
        settings = settings_from(opt, no_collision=no_collision, no_cache=no_cache, **values)
        check_output(json_out, (path,))
        check_report(report_dir, renderer)
        if (
            json_out not in (None, "-")
            and report_dir is not None
            and os.path.abspath(json_out) == os.path.abspath(report_dir)
        ):
            raise GraspkitError(json_out, "--json and --report name the same path")
        res = api.synthesize(path, settings, progress=_progress_printer(log, settings), log=log)
    except GraspkitError as exc:
        if interrupted(exc):  # Ctrl-C inside a C extension's import surfaces as another error
            raise KeyboardInterrupt from None
        fail(str(exc))
        return
    if json_out is not None:
        write_result(res, json_out)
    if report_dir is not None:
        write_report(res, report_dir, renderer, width, height, quiet)
    if not quiet:
        g, t = res.doc["grasp"], res.doc["timings"]
        out = sys.stderr if json_out == "-" else sys.stdout
        print(
            f"best grasp: Q {g['quality']:.4f}  R {g['reachability']:.3f} (bound {reach})  objective {g['objective']:.4f}  "
            f"force-closed {'yes' if g['force_closed'] else 'no'}  reachable {'yes' if g['reachable'] else 'no'}\n"
            f"faces {g['faces']}  evaluations {res.doc['evaluations']}  "
            f"time load {t['load_s']:.2f}s hierarchy {t['hierarchy_s']:.2f}s search {t['search_s']:.2f}s",
            file=out,
        )
        if res.doc.get("infeasible"):
            print(f"infeasible: {res.doc['infeasible']['reason']}", file=out)


def _progress_printer(log: Any, settings: Settings) -> Any:
    """A `progress(done, total, run)` printing one line per run (when there is more than one)."""
    best: list[Any] = []

    def progress(done: int, total: int | None, r: Any) -> None:
        from graspkit.multilevel import ranked

        best[:] = ranked([r, *best], settings.objective != "paper")[:1]
        if total is None or total > 1:
            of = f"/{total}" if total else ""
            log(
                f"  run {done}{of} seed {r.seed}: objective {r.objective:.4f}, Q {r.quality:.4f}, "
                f"R {r.reachability:.3f}{'' if r.feasible else ' (infeasible)'}; best Q {best[0].quality:.4f}"
            )

    return progress


def write_result(res: Any, target: str) -> None:
    """Write the JSON atomically; a failure (disk full, vanished directory) is the one-line error."""
    try:
        res.to_json(target)
    except OSError as exc:
        fail(f"{target}: cannot write: {exc.strerror or exc}")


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


def write_report(res: Any, out: str, renderer: str, width: int, height: int, quiet: bool) -> None:
    """Write the PNG report; a GraspkitError becomes the one-line error and exit code 2."""
    log = (lambda msg: None) if quiet else echo_err
    try:
        rep = res.report(out, renderer, width, height, log)
    except GraspkitError as exc:
        fail(str(exc))
        return
    except OSError as exc:  # disk full, directory removed meanwhile: nothing was published
        fail(f"{out}: cannot write the report: {exc.strerror or exc}")
        return
    if rep.missing and quiet:
        echo_err(f"graspkit: report: {rep.missing}")
    log(f"graspkit: report: wrote {len(rep.files)} files to {out} (open {os.path.join(out, 'index.html')})")


@app.command("report")
def report_cmd(
    result_json: Annotated[Path, typer.Argument(help="A result written by `graspkit run --json`.")],
    out: Annotated[
        str, typer.Option("--out", "-o", help="Directory for the PNGs and index.html (created if missing).")
    ],
    renderer: Renderer = "auto",
    width: Width = 800,
    height: Height = 600,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Only errors and warnings on stderr.")] = False,
) -> None:
    """Render the off-screen PNG report of a saved result (re-loads its mesh, rebuilds the hierarchy)."""
    from graspkit import report
    from graspkit.result import Result

    try:
        check_report(out, renderer)
        res = Result.from_json(str(result_json))
        res.mesh, res.hierarchy = report.rebuild(res.doc, str(result_json))
    except GraspkitError as exc:
        fail(str(exc))
        return
    write_report(res, out, renderer, width, height, quiet)


@app.command()
def plugins(
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Also show entry points and options.")] = False,
) -> None:
    """List every registered strategy per group (renderers too), with its package, version and description."""
    from graspkit.plugin import registry

    for line in registry.listing(verbose):
        typer.echo(line)
    bad = registry.broken()
    if bad:
        typer.echo(f"{len(bad)} broken plugin(s): " + ", ".join(f"{e.group} {e.name!r} ({e.source})" for e in bad))


def _summary(res: Any, what: str, reach: float, json_out: str | None, extra: str) -> None:
    g = res.doc["grasp"]
    print(f"{what}: Q {g['quality']:.4f}  R {g['reachability']:.3f} (bound {reach})  objective {g['objective']:.4f}  "
          f"force-closed {'yes' if g['force_closed'] else 'no'}\nfaces {g['faces']}{extra}",
          file=sys.stderr if json_out == "-" else sys.stdout)  # fmt: skip


@app.command()
def sample(
    mesh: MeshArg = None,
    contacts: Contacts = D.contacts,
    mu: Mu = D.mu,
    cone_edges: ConeEdges = D.cone_edges,
    reach: Annotated[
        float, typer.Option("--reach", "-r", min=0.0, help="Reachability bound r: only grasps with R <= r are kept.")
    ] = D.reach,
    alpha: Alpha = D.alpha,
    samples: Annotated[int, typer.Option("--samples", "-n", min=1, help="Reachable grasps per batch N.")] = 50_000,
    batches: Annotated[int, typer.Option("--batches", min=1, help="Independent batches; batch i uses seed + i.")] = 1,
    seed: Seed = D.seed,
    exhaustive: Exhaustive = D.exhaustive,
    json_out: JsonOut = None,
    quiet: Quiet = False,
) -> None:
    """Sec. V-E baseline: best of N reachable grasps drawn uniformly from MESH's faces, per batch."""
    from graspkit import api
    from graspkit.files import check_output

    path = str(mesh) if mesh is not None else api.default_mesh()
    try:
        check_output(json_out, (path,))
        settings = settings_from(contacts=contacts, mu=mu, cone_edges=cone_edges, reach=reach, alpha=alpha,
                                 seed=seed, exhaustive=exhaustive)  # fmt: skip
        res = api.sample(path, settings, samples=samples, batches=batches, log=None if quiet else echo_err)
    except GraspkitError as exc:
        fail(str(exc))
        return
    if json_out is not None:
        write_result(res, json_out)
    if not quiet:
        doc = res.doc
        _summary(res, "best sampled grasp", reach, json_out,
                 f"  draws {doc['draws']}  exact hulls {doc['evaluations']}  time {doc['timings']['search_s']:.2f}s")  # fmt: skip


@app.command()
def close(
    mesh: MeshArg = None,
    contacts: Contacts = D.contacts,
    mu: Mu = D.mu,
    cone_edges: ConeEdges = D.cone_edges,
    reach: Reach = D.reach,
    alpha: Alpha = D.alpha,
    levels: Levels = D.levels,
    top_faces: TopFaces = D.top_faces,
    init: Init = D.init,
    opt: Opt = [],  # noqa: B006
    approach: Annotated[
        str,
        typer.Option(
            "--approach",
            help="Approach line: 'normal' (start face's inward normal) or 'center' (towards the centre of mass).",
        ),
    ] = "normal",
    seed: Seed = D.seed,
    restarts: Restarts = D.restarts,
    json_out: JsonOut = None,
    quiet: Quiet = False,
) -> None:
    """Sec. V-F baseline: close one virtual fingertip per contact along an approach line onto MESH.

    The starts are exactly `run`'s with --no-collision and the same options (top-level faces of the
    initialiser); each fingertip starts outside the object and stops at the first hit.
    """
    from graspkit import api
    from graspkit.files import check_output

    path = str(mesh) if mesh is not None else api.default_mesh()
    try:
        check_output(json_out, (path,))
        settings = settings_from(opt, no_collision=True, contacts=contacts, mu=mu, cone_edges=cone_edges, reach=reach,
                                 alpha=alpha, levels=levels, top_faces=top_faces, init=init, seed=seed,
                                 restarts=restarts)  # fmt: skip
        res = api.close(path, settings, approach=approach)
    except GraspkitError as exc:
        fail(str(exc))
        return
    if json_out is not None:
        write_result(res, json_out)
    if not quiet:
        _summary(res, f"best closed grasp of {len(res.doc['runs'])}", reach, json_out, "")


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
    from graspkit import mesh as meshmod
    from graspkit import multilevel
    from graspkit.study import experiments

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
    from graspkit import api, viewer

    given = {"contacts": contacts, "mu": mu, "reach": reach, "seed": seed, "restarts": restarts, "fingertip": collision}
    try:
        viewer.main(
            str(target) if target is not None else api.default_mesh(),
            overrides={k: v for k, v in given.items() if v is not None},
            levels=levels,
            top_faces=top_faces,
            screenshot=screenshot,
            width=width,
            height=height,
        )
    except GraspkitError as exc:
        fail(str(exc))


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


@app.command()
def version() -> None:
    """Print graspkit's version."""
    from graspkit import __version__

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


from graspkit.batch.command import batch_command  # noqa: E402 (reuses the option aliases above; light imports)

app.command("batch")(batch_command)
