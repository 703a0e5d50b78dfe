"""The `graspkit batch` command: `graspkit.batch` with `graspkit run`'s options for every mesh."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from graspkit.cli.options import (
    Alpha,
    Beam,
    BeamMax,
    ConeEdges,
    Contacts,
    D,
    Exhaustive,
    FingerLength,
    FingerRadius,
    Init,
    Kicks,
    Levels,
    Mu,
    Neighborhood,
    NoCache,
    NoCollision,
    Objective,
    Opt,
    Quality,
    Quiet,
    Reach,
    Reachability,
    Restarts,
    Seed,
    TimeBudget,
    TopFaces,
    fail,
    settings_from,
)
from graspkit.errors import GraspkitError
from graspkit.settings import Settings

Inputs = Annotated[
    list[Path],
    typer.Argument(help="Mesh files, folders (searched recursively: .off .ply .obj .stl) or manifests (.csv, .jsonl)."),
]
Out = Annotated[Path, typer.Option("--out", "-o", help="Directory for results/<name>.json and summary.csv.")]
BatchWorkers = Annotated[
    int, typer.Option("--workers", "-j", min=0, help="Dask worker processes of the local cluster (0: one per core).")
]
MemoryLimit = Annotated[
    str, typer.Option("--memory-limit", help="Memory per worker and per search, e.g. 2GB (auto: RAM / workers).")
]
Scheduler = Annotated[
    str | None,
    typer.Option("--scheduler", help="Use the Dask cluster at tcp://HOST:PORT (graspkit does not start or stop it)."),
]
Timeout = Annotated[float | None, typer.Option("--timeout", min=0.001, help="Stop a mesh's search after SECONDS.")]
Retries = Annotated[
    int, typer.Option("--retries", min=0, help="Re-runs of a task whose worker or search process died.")
]
CacheDir = Annotated[Path | None, typer.Option("--cache-dir", help="Hierarchy cache directory shared by the workers.")]
RetryFailed = Annotated[
    bool, typer.Option("--retry-failed", help="Also rerun meshes that failed before with the same parameters.")
]


def batch_command(
    inputs: Inputs,
    out: Out,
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
    beam_max: BeamMax = D.beam_max,
    kicks: Kicks = D.kicks,
    time_budget: TimeBudget = D.time_budget,
    exhaustive: Exhaustive = D.exhaustive,
    no_cache: NoCache = False,
    finger_radius: FingerRadius = D.finger_radius,
    finger_length: FingerLength = D.finger_length,
    no_collision: NoCollision = False,
    workers: BatchWorkers = 0,
    memory_limit: MemoryLimit = "auto",
    scheduler: Scheduler = None,
    timeout: Timeout = None,
    retries: Retries = 2,
    cache_dir: CacheDir = None,
    retry_failed: RetryFailed = False,
    quiet: Quiet = False,
) -> None:
    """Grasps for many meshes on Dask: one result JSON per mesh, summary.csv, resumable.

    Every `graspkit run` option applies to every mesh; a manifest line can override them per
    mesh. Rerunning skips meshes whose result has the same content hash and parameters.
    Exit code: 0 every mesh has a grasp, 3 some have none (status no-grasp), 1 some failed,
    timed out or crashed, 2 bad options or inputs, 130 interrupted (rerun to resume).
    """
    from graspkit.batching import batch
    from graspkit.batching.store import NO_GRASP, OK

    values = {k: v for k, v in locals().items() if k in Settings.__dataclass_fields__ and k != "workers"}
    try:
        settings = settings_from(opt, no_collision=no_collision, no_cache=no_cache, **values)
        rows = batch([str(p) for p in inputs], out, settings=settings, scheduler=scheduler, workers=workers,
                     memory_limit=memory_limit, timeout=timeout, retries=retries, cache_dir=cache_dir,
                     retry_failed=retry_failed, progress=not quiet)  # fmt: skip
    except GraspkitError as exc:
        fail(str(exc))
        return
    statuses = {r["status"] for r in rows}
    if statuses - {OK, NO_GRASP}:
        raise typer.Exit(1)
    if NO_GRASP in statuses:
        raise typer.Exit(3)
