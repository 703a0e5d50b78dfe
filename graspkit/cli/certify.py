"""`graspkit certify MESH`: a proven upper bound on the best grasp, and the best grasp met."""

from __future__ import annotations

import sys
from typing import Annotated, Any

import typer

from graspkit.cli.app import app, interrupted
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
    settings_from,
    settings_options,
)
from graspkit.errors import GraspkitError

Gap = Annotated[float, typer.Option("--gap", help="Stop once (bound - best) / bound is at most this (0 <= G < 1).")]
CertifyBudget = Annotated[
    float | None, typer.Option("--time-budget", help="Seconds of branch and bound; then report the current bound.")
]


@app.command("certify")
@settings_options(exclude=("time_budget", "workers"))
def certify_command(
    mesh: MeshArg = None,
    gap: Gap = 0.01,
    time_budget: CertifyBudget = None,
    json_out: JsonOut = None,
    quiet: Quiet = False,
    report_dir: ReportDir = None,
    renderer: Renderer = "auto",
    width: Width = 800,
    height: Height = 600,
    **given: Any,
) -> None:
    """Prove an upper bound on the best grasp MESH admits (branch and bound seeded by a default run).

    With --report, the report (as `graspkit run --report`) has a Certificate section.
    """
    from graspkit import api
    from graspkit.certification import certify
    from graspkit.cli.commands import check_report, closed_stdout_is_a_sink, write_report, write_result
    from graspkit.files import check_output
    from graspkit.report.certificate import status

    path = str(mesh) if mesh is not None else api.default_mesh()
    log = (lambda msg: None) if quiet else echo_err
    try:
        settings = settings_from(given)
        check_output(json_out, (path,))
        closed_stdout_is_a_sink()
        check_report(report_dir, renderer, json_out)
        res = certify(path, settings, gap=gap, time_budget=time_budget, progress=None if quiet else _progress(log),
                      log=log)  # fmt: skip
    except GraspkitError as exc:
        if interrupted(exc):
            raise KeyboardInterrupt from None
        fail(str(flagged(exc, gap="--gap")))
        return
    if json_out is not None:
        write_result(res, json_out)
    if report_dir is not None:
        write_report(res, report_dir, renderer, width, height, quiet)
    if not quiet:
        c, g = res.doc["certificate"], res.doc["grasp"]
        out = sys.stderr if json_out == "-" else sys.stdout
        ub = "none (no grasp can count)" if c["upper_bound"] is None else f"{c['upper_bound']:.4f}"
        best = "none" if c["best"] is None else f"{c['best']:.4f}"
        print(
            f"certificate: best {best}  upper bound {ub}  gap {100 * c['gap']:.2f}%  {status(c)} "
            f"({c['stopped']}; {c['nodes']} nodes, {c['open_nodes']} open, {c['leaves']} exact, {c['seconds']:.1f}s)\n"
            f"best grasp: Q {g['quality']:.4f}  R {g['reachability']:.3f} (bound {settings.reach})  faces {g['faces']}",
            file=out,
        )
        if res.no_grasp:
            print(f"no grasp: {res.no_grasp}", file=out)
    if res.no_grasp:  # as `graspkit run`: a result, but no grasp a hand can use
        raise typer.Exit(3)


def _progress(log: Any) -> Any:
    def show(step: Any) -> None:
        best = "none" if step.best is None else f"{step.best:.4f}"
        log(f"  {step.seconds:6.1f}s nodes {step.nodes}  open {step.open_nodes}  bound {step.upper_bound:.4f}  "
            f"best {best}  gap {100 * step.gap:.2f}%")  # fmt: skip

    return show
