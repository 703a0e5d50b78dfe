"""The `graspkit batch` command: `graspkit.batch` with `graspkit run`'s options for every mesh."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from graspkit.cli.options import Quiet, fail, flagged, settings_from, settings_options
from graspkit.errors import GraspkitError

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


@settings_options(exclude=("workers",))
def batch_command(
    inputs: Inputs,
    out: Out,
    workers: BatchWorkers = 0,
    memory_limit: MemoryLimit = "auto",
    scheduler: Scheduler = None,
    timeout: Timeout = None,
    retries: Retries = 2,
    cache_dir: CacheDir = None,
    retry_failed: RetryFailed = False,
    quiet: Quiet = False,
    **given: Any,
) -> None:
    """Grasps for many meshes on Dask: one result JSON per mesh, summary.csv, resumable.

    Every `graspkit run` option applies to every mesh; a manifest line can override them per
    mesh. Rerunning skips meshes whose result has the same content hash and parameters.
    Exit code: 0 every mesh has a grasp, 3 some have none (status no-grasp), 1 some failed,
    timed out or crashed, 2 bad options or inputs, 130 interrupted (rerun to resume).
    """
    from graspkit.batching import batch
    from graspkit.batching.store import NO_GRASP, OK

    try:
        settings = settings_from(given)
        rows = batch([str(p) for p in inputs], out, settings=settings, scheduler=scheduler, workers=workers,
                     memory_limit=memory_limit, timeout=timeout, retries=retries, cache_dir=cache_dir,
                     retry_failed=retry_failed, progress=not quiet)  # fmt: skip
    except GraspkitError as exc:
        fail(str(flagged(exc, memory_limit="--memory-limit", scheduler="--scheduler")))
        return
    statuses = {r["status"] for r in rows}
    if statuses - {OK, NO_GRASP}:
        raise typer.Exit(1)
    if NO_GRASP in statuses:
        raise typer.Exit(3)
