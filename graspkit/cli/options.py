"""Every command-line option, declared once (flag, range, help) and mapped to one `Settings` field."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from graspkit.settings import Settings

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
        "--beam", min=1, max=64, help="'feasible' objective: grasps the run carries from its entry level to level 0."
    ),
]
BeamMax = Annotated[
    int,
    typer.Option(
        "--beam-max",
        min=1,
        max=64,
        help="'feasible' objective: most strands a run starts (at least --beam); beyond --beam, one more at a "
        "time until two strands end at (or within 1% of) the best grasp. None are added with --beam 1.",
    ),
]
Kicks = Annotated[
    int,
    typer.Option(
        "--kicks",
        min=0,
        max=64,
        help="'feasible' objective: level-0 kicks after the strands: every contact of the best grasp moved "
        "2-4 rings away, climbed again, kept if better (0: none). None with --beam 1.",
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
