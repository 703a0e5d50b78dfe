"""The commands: thin callers of the facade (`graspkit.api`), heavy imports inside each."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from graspkit.cli.app import app, fast_exit, interrupted, say_interrupted
from graspkit.cli.options import (
    Height,
    JsonOut,
    MeshArg,
    Quiet,
    Renderer,
    ReportDir,
    Width,
    echo_err,
    fail,
    flagged,
    overrides_from,
    settings_from,
    settings_options,
)
from graspkit.errors import GraspkitError
from graspkit.settings import DEFAULTS, SPECS, STUDY_DEFAULTS, Settings

# --------------------------------------------------------------------------- run


def stop_interrupted() -> None:
    """Ctrl-C: say so and end with exit code 130 (typer would end with 130 silently)."""
    say_interrupted()
    raise typer.Exit(130)


def closed_stdout_is_a_sink() -> None:
    """A closed standard output (``>&-``) leaves ``sys.stdout`` None: make it a sink so the
    summary and the exit's flush work, after `check_output` has refused ``--json -`` on it."""
    if sys.stdout is None:
        sys.stdout = open(os.devnull, "w", encoding="utf-8")  # noqa: SIM115 (lives as long as the process)


@app.command()
@settings_options()
def run(
    mesh: MeshArg = None,
    json_out: JsonOut = None,
    quiet: Quiet = False,
    report_dir: ReportDir = None,
    renderer: Renderer = "auto",
    width: Width = 800,
    height: Height = 600,
    **given: Any,
) -> None:
    """Synthesise a force-closed, reachable fingertip grasp on MESH.

    Exit code: 0 a grasp was found, 3 the result holds no force-closed reachable grasp (it is
    still written; the reason is printed), 2 bad input or options, 130 interrupted.
    """
    from graspkit import api
    from graspkit.files import check_output

    if report_dir is None:  # a report renders in a child process: that command ends as usual
        fast_exit()

    path = str(mesh) if mesh is not None else api.default_mesh()
    log = (lambda msg: None) if quiet else echo_err
    try:
        settings = settings_from(given)
        check_output(json_out, (path,))
        closed_stdout_is_a_sink()
        check_report(report_dir, renderer, json_out)
        res = api.synthesize(path, settings, progress=_progress_printer(log, settings), log=log)
    except KeyboardInterrupt:
        stop_interrupted()
        return
    except GraspkitError as exc:
        if interrupted(exc):  # Ctrl-C inside a C extension's import surfaces as another error
            stop_interrupted()
        closed_stdout_is_a_sink()
        fail(str(flagged(exc)))
        return
    except Exception as exc:  # e.g. Open3D's ImportError when Ctrl-C cut its import short
        if interrupted(exc):
            stop_interrupted()
        raise
    if json_out is not None:
        write_result(res, json_out)
    if report_dir is not None:
        write_report(res, report_dir, renderer, width, height, quiet)
    if not quiet:
        g, t = res.doc["grasp"], res.doc["timings"]
        out = sys.stderr if json_out == "-" else sys.stdout
        print(
            f"best grasp: Q {g['quality']:.4f}  R {g['reachability']:.3f} (bound {settings.reach})  objective {g['objective']:.4f}  "
            f"force-closed {'yes' if g['force_closed'] else 'no'}  reachable {'yes' if g['reachable'] else 'no'}\n"
            f"faces {g['faces']}  evaluations {res.doc['evaluations']}  "
            f"time load {t['load_s']:.2f}s hierarchy {t['hierarchy_s']:.2f}s search {t['search_s']:.2f}s",
            file=out,
        )
        if res.no_grasp:
            print(f"no grasp: {res.no_grasp}", file=out)
    if res.no_grasp:  # a result, but no grasp a hand can use: its own exit code (as in `graspkit batch`)
        raise typer.Exit(3)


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
    except KeyboardInterrupt:
        stop_interrupted()
    except GraspkitError as exc:
        fail(str(flagged(exc, path="--json")))
    except OSError as exc:
        fail(f"{target}: cannot write: {exc.strerror or exc}")


def check_report(report_dir: str | None, renderer: str, json_out: str | None = None) -> None:
    """Fail before any work on a report directory or renderer name that cannot be used, or a
    report directory that is also the `--json` file."""
    if report_dir is None:
        return
    if json_out not in (None, "-") and os.path.abspath(json_out) == os.path.abspath(report_dir):
        raise GraspkitError(json_out, "--json and --report name the same path")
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
    except KeyboardInterrupt:
        stop_interrupted()
        return
    except GraspkitError as exc:
        fail(str(flagged(exc, renderer="--renderer")))
        return
    except OSError as exc:  # disk full, directory removed meanwhile: nothing was published
        fail(f"{out}: cannot write the report: {exc.strerror or exc}")
        return
    if rep.missing and quiet:
        echo_err(f"graspkit: report: {rep.missing}")
    log(f"graspkit: report: wrote {len(rep.files)} files to {out} (open {os.path.join(out, 'index.html')})")


@app.command("report")
def report_cmd(
    result_json: Annotated[
        Path, typer.Argument(help="A result written by `graspkit run --json` (or `certify`: with its certificate).")
    ],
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
        report.certificate_of(res.doc, str(result_json))  # a certified result's certificate, checked
        res.mesh, res.hierarchy = report.rebuild(res.doc, str(result_json))
    except GraspkitError as exc:
        fail(str(flagged(exc, renderer="--renderer")))
        return
    write_report(res, out, renderer, width, height, quiet)


@app.command()
def plugins(
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Also show entry points and options.")] = False,
) -> None:
    """List every registered strategy per group (renderers too), with its package, version and description."""
    from graspkit.plugin import registry

    fast_exit()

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
@settings_options(include=("contacts", "mu", "cone_edges", "reach", "alpha", "seed", "exhaustive"))
def sample(
    mesh: MeshArg = None,
    samples: Annotated[int, typer.Option("--samples", "-n", min=1, help="Reachable grasps per batch N.")] = 50_000,
    batches: Annotated[int, typer.Option("--batches", min=1, help="Independent batches; batch i uses seed + i.")] = 1,
    json_out: JsonOut = None,
    quiet: Quiet = False,
    **given: Any,
) -> None:
    """Sec. V-E baseline: best of N reachable grasps drawn uniformly from MESH's outside faces, per batch."""
    from graspkit import api
    from graspkit.files import check_output

    path = str(mesh) if mesh is not None else api.default_mesh()
    try:
        check_output(json_out, (path,))
        closed_stdout_is_a_sink()
        settings = settings_from(given)
        res = api.sample(path, settings, samples=samples, batches=batches, log=None if quiet else echo_err)
    except GraspkitError as exc:
        closed_stdout_is_a_sink()
        fail(str(flagged(exc, samples="--samples", batches="--batches")))
        return
    if json_out is not None:
        write_result(res, json_out)
    if not quiet:
        doc = res.doc
        _summary(res, "best sampled grasp", settings.reach, json_out,
                 f"  draws {doc['draws']}  exact hulls {doc['evaluations']}  time {doc['timings']['search_s']:.2f}s")  # fmt: skip


@app.command()
@settings_options(include=("contacts", "mu", "cone_edges", "reach", "alpha", "levels", "top_faces", "init",
                           "options", "seed", "restarts"))  # fmt: skip
def close(
    mesh: MeshArg = None,
    approach: Annotated[
        str,
        typer.Option(
            "--approach",
            help="Approach line: 'normal' (start face's inward normal) or 'center' (towards the centre of mass).",
        ),
    ] = "normal",
    json_out: JsonOut = None,
    quiet: Quiet = False,
    **given: Any,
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
        closed_stdout_is_a_sink()
        settings = settings_from(given, fingertip=False)
        res = api.close(path, settings, approach=approach)
    except GraspkitError as exc:
        closed_stdout_is_a_sink()
        fail(str(flagged(exc, approach="--approach")))
        return
    if json_out is not None:
        write_result(res, json_out)
    if not quiet:
        _summary(res, f"best closed grasp of {len(res.doc['runs'])}", settings.reach, json_out, "")


@app.command()
def experiment(
    name: str = typer.Argument(
        ...,
        help="levels, neighbors, complexity, neighborhood, sampling, heuristic, contacts (Sec. V); "
        "feasibility, best-known, anytime (graspkit's default run).",
    ),
    meshes: list[Path] = typer.Argument(..., help="One or more meshes."),
    runs: int = typer.Option(
        STUDY_DEFAULTS.runs, "--runs", min=1, help="Runs per mesh and setting (heuristic: kmeans start sets of 20)."
    ),
    out: str = typer.Option("experiments", "--out", "-o", help="Directory for NAME.csv, NAME.json and the PNGs."),
    seed: int = typer.Option(
        DEFAULTS.seed, "--seed", min=SPECS["seed"].low, help="Seed of run 0; run i uses seed + i."
    ),
    levels: str | None = typer.Option(
        None,
        "--levels",
        help="Coarsening steps: a comma list for `levels` (default 0,1,2,3,4,6,8,10), else one number (default 4; `neighbors` 10).",
    ),
    top_faces: int = typer.Option(
        DEFAULTS.top_faces, "--top-faces", min=SPECS["top_faces"].low, help="Faces o wanted at the top level."
    ),
    samples: int = typer.Option(
        STUDY_DEFAULTS.samples, "--samples", min=1, help="`sampling`: reachable grasps per batch."
    ),
    contacts: str | None = typer.Option(None, "--contacts", help="`contacts`: comma list of m (default 3,4,5)."),
    restarts: int = typer.Option(
        STUDY_DEFAULTS.restarts, "--restarts", min=1, help="`best-known`: restarts of its many-restart method."
    ),
    workers: int = typer.Option(0, "--workers", min=0, help="Processes (0: one per core)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
) -> None:
    """Run (or resume from OUT/NAME.csv) one of the paper's experiments of Sec. V, or one of graspkit's
    own (feasibility, best-known, anytime; --runs: seeds per setting), and plot it."""
    from graspkit import mesh as meshmod
    from graspkit.restarts import default_workers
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
        from graspkit.files import check_output_dir

        check_output_dir(out, "--out", parents=True)  # written into (resumed from), a link followed, never replaced
        for m in meshes:
            meshmod.load(str(m))  # fail before any work on a bad mesh
        cfg = experiments.Config(runs=runs, seed=seed, levels=lv, top_faces=top_faces, samples=samples, contacts=ms, restarts=restarts,
                                 workers=workers or default_workers(2))  # fmt: skip
        summary = experiments.run_experiment(name, [str(m) for m in meshes], cfg, out, progress=not quiet)
    except GraspkitError as exc:
        fail(str(exc))
        return
    if not quiet:
        typer.echo(f"graspkit: {name}: {summary['rows']} rows in {os.path.join(out, name + '.csv')}; "
                   f"summary {name}.json; plots {', '.join(summary['plots'])}", err=True)  # fmt: skip


@app.command()
@settings_options(include=("contacts", "mu", "reach", "seed", "restarts", "fingertip", "levels", "top_faces"),
                  optional=True)  # fmt: skip
def view(
    target: Path | None = typer.Argument(
        None, help="A mesh (OFF, PLY, OBJ, STL; searched at once) or a result JSON (default: meshes/bean.off)."
    ),
    screenshot: str | None = typer.Option(
        None, "--screenshot", help="Render the window once into this PNG and exit (for docs and tests)."
    ),
    width: int = typer.Option(1280, "--width", min=320, max=8192, help="Window width in pixels."),
    height: int = typer.Option(860, "--height", min=240, max=8192, help="Window height in pixels."),
    **given: Any,
) -> None:
    """Interactive Open3D window: the grasp, its runs, levels and search path; move contacts, climb, search."""
    from graspkit import api, viewer

    overrides = overrides_from(given, optional=True)
    levels, top_faces = overrides.pop("levels", None), overrides.pop("top_faces", None)
    try:
        viewer.main(
            str(target) if target is not None else api.default_mesh(),
            overrides=overrides,
            levels=levels,
            top_faces=top_faces,
            screenshot=screenshot,
            width=width,
            height=height,
        )
    except GraspkitError as exc:
        fail(str(flagged(exc)))


@app.command()
def version() -> None:
    """Print graspkit's version."""
    from graspkit import __version__

    typer.echo(__version__)
