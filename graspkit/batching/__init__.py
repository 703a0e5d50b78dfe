"""`graspkit batch`: grasps for thousands of meshes on Dask, resumable, one failure never the batch's.

    import graspkit
    rows = graspkit.batch(["meshes/", "more.csv"], out="runs/ds1", reach=0.4)   # own LocalCluster
    df = graspkit.batch(paths, out="runs/ds1", client=my_client, frame=True)    # a notebook's cluster

Modules: `inputs` (files, folders, manifests with per-mesh overrides), `store` (result names,
idempotency keys, summary table), `task` (what a worker runs: the search in a forked child with
a deadline), `engine` (the Dask client, submission, progress), `command` (the typer command).
"""

from __future__ import annotations

import os
import statistics
import sys
from collections.abc import Callable, Iterable
from typing import Any

from graspkit import extras
from graspkit.errors import GraspkitError
from graspkit.settings import Settings


def batch(
    inputs: Iterable[str | os.PathLike] | str | os.PathLike,
    out: str | os.PathLike,
    *,
    settings: Settings | None = None,
    client: Any = None,
    scheduler: str | None = None,
    workers: int = 0,
    memory_limit: str | None = "auto",
    timeout: float | None = None,
    retries: int = 2,
    cache_dir: str | os.PathLike | None = None,
    retry_failed: bool = False,
    progress: bool = False,
    dashboard: bool = True,
    frame: bool = False,
    log: Callable[[str], None] | None = None,
    **changes: Any,
) -> Any:
    """Run `graspkit.synthesize` on every mesh of `inputs`; the summary, one row per mesh.

    `inputs`: mesh files, folders (searched recursively for .off .ply .obj .stl) and manifests
    (CSV or JSON lines with ``path`` and per-mesh `Settings` overrides). `settings` and keyword
    `changes` (any `Settings` field, e.g. ``reach=0.4``) apply to every mesh. Writes
    ``out/results/<name>.json`` per mesh and ``out/summary.csv`` (and ``.parquet`` with pyarrow).

    The engine is `client` (a `distributed.Client` you own), else a client of `scheduler`
    (``tcp://host:port``), else a LocalCluster of `workers` processes (0: one per core) with
    `memory_limit` each, closed at the end. A result with the same content hash and parameters is
    reused (``reused`` True); failures with the same key too, except crashes, unless
    `retry_failed`. A mesh over `timeout` seconds is stopped; a task whose worker or search
    process dies is retried up to `retries` times. `cache_dir` shares the hierarchy cache.
    Returns a list of dicts (`store.COLUMNS`), or a pandas DataFrame with `frame`.
    """
    from graspkit.batching import engine, store
    from graspkit.batching import inputs as inputs_mod
    from graspkit.batching.task import Spec

    for module in extras.EXTRAS["batch"]:  # before any output: a missing Dask is a one-line error
        extras.require(module, "batch", "graspkit batch")
    if frame:
        extras.require("pandas", "parquet", "graspkit.batch(frame=True)")
    base = (settings or Settings()).replace(**changes)
    base.check()
    for label, value, ok in (("--timeout", timeout, timeout is None or (isinstance(timeout, int | float) and timeout > 0)),
                             ("--retries", retries, isinstance(retries, int) and retries >= 0),
                             ("--workers", workers, isinstance(workers, int) and workers >= 0)):  # fmt: skip
        if not ok:
            raise GraspkitError(label, f"cannot use {value!r}")
    if isinstance(inputs, str | os.PathLike):
        inputs = [inputs]
    jobs = inputs_mod.discover(list(inputs), base)
    if not jobs:
        raise GraspkitError(" ".join(map(str, inputs)) or "inputs", "no meshes found (.off .ply .obj .stl)")
    out = os.fspath(out)
    if client is None and scheduler is None:
        _check_main_guard()
    limit = _bytes(memory_limit)
    st = store.Store(out).create()
    st.sweep()  # temporary files of writers that died (a crashed or killed earlier run)
    cache = None if cache_dir is None else os.path.abspath(os.fspath(cache_dir))
    rows: list[dict[str, Any] | None] = []
    todo: list[tuple[int, Spec]] = []
    for job in jobs:
        s = job.settings(base)
        name = store.result_name(job.path)
        if job.problem is not None:  # a FIFO, a device, a link loop: never opened, never sent to a worker
            rows.append(_unreadable(job, name))
            continue
        row = st.previous(name, job.path, s, timeout, retry_failed)
        rows.append(row)
        if row is None:
            todo.append((len(rows) - 1, Spec(job.path, name, job.origin, s, st.out, timeout, cache, limit)))
    say = log or ((lambda msg: print(msg, file=sys.stderr)) if progress else (lambda msg: None))
    for damaged in st.damaged:
        say(f"graspkit: batch: {damaged}: not a record graspkit wrote (damaged or foreign): its mesh runs again")
    say(f"graspkit: batch: {len(jobs)} mesh(es), {len(jobs) - len(todo)} already done, {len(todo)} to run")
    if todo:
        done = [r for r in rows if r is not None]
        n_workers = _workers(workers, len(todo), say) if client is None and scheduler is None else workers
        try:
            with engine.connect(client, scheduler, n_workers, memory_limit, retries, dashboard and progress, say) as c:
                bar = engine.Progress(len(todo), engine.slots_of(c)) if progress else None
                fresh = engine.execute(c, [spec for _, spec in todo], retries, bar, on_row=_saver(st, done))
        except BaseException as exc:  # interrupted or the cluster went away: keep a summary of what finished
            st.write_summary(done)
            if isinstance(exc, KeyboardInterrupt):
                say(f"graspkit: batch: interrupted: {len(done)} of {len(jobs)} mesh(es) done, the rest stopped; "
                    f"{os.path.join(st.out, 'summary.csv')} lists them; run the same batch again to resume "
                    "(finished meshes are reused)")  # fmt: skip
            raise
        for (i, _), row in zip(todo, fresh, strict=True):
            rows[i] = row
    final = [r for r in rows if r is not None]
    st.write_summary(final)
    st.sweep()  # a worker killed mid-write this run (its search retried elsewhere)
    if progress:
        say(table(final))
    if frame:
        pd = extras.require("pandas", "parquet", "graspkit.batch(frame=True)")
        return pd.DataFrame(final, columns=list(store.COLUMNS))
    return final


def _unreadable(job: Any, name: str) -> dict[str, Any]:
    """The failed row of a job whose file cannot be read (see `inputs.unreadable`)."""
    from graspkit.batching import store

    return {"name": name, "path": job.path, "content_hash": "", "faces": None, "status": store.FAILED,
            "error": job.problem, "seconds": 0.0, "worker": "", "reused": False, "key": "", "origin": job.origin}  # fmt: skip


def _workers(asked: int, tasks: int, say: Callable[[str], None]) -> int:
    """Worker processes of the LocalCluster: what was asked, at most one per core and per mesh to run (said once)."""
    cores = os.cpu_count() or 1
    n = min(asked or cores, cores, tasks)
    if asked and asked > n:
        say(f"graspkit: batch: --workers {asked} capped at {n} (one per core and per mesh to run; "
            "more processes than cores only add memory)")  # fmt: skip
    return n


def _check_main_guard() -> None:
    """Refuse to start a LocalCluster from a module being imported by a worker process it spawned.

    Dask starts each worker with multiprocessing's spawn, which imports the calling script again
    as ``__mp_main__``: a script that calls `graspkit.batch` at its top level, without an
    ``if __name__ == "__main__":`` guard, would start a cluster in every worker (Dask's own error
    is "Nanny failed to start").
    """
    import multiprocessing

    main = sys.modules.get("__main__")
    if multiprocessing.parent_process() is not None and getattr(main, "__name__", "") == "__mp_main__":
        raise GraspkitError(
            getattr(main, "__file__", None) or "graspkit.batch",
            "graspkit.batch was called while a Dask worker imported this script; put the call under "
            '`if __name__ == "__main__":` (worker processes import the script again)',
        )


def _saver(st: Any, rows: list[dict[str, Any]]) -> Callable[[dict[str, Any]], None]:
    """Rewrite the summary every 50 finished meshes, so an interrupted batch leaves a current one."""

    def save(row: dict[str, Any]) -> None:
        rows.append(row)
        if len(rows) % 50 == 0:
            st.write_summary(rows)

    return save


def _bytes(limit: str | int | None) -> int | None:
    if limit in (None, "auto", "0", 0):
        return None
    if isinstance(limit, int):
        return limit
    parse_bytes = extras.require("dask.utils", "batch", "graspkit batch").parse_bytes
    try:
        return int(parse_bytes(limit))
    except (ValueError, TypeError):
        raise GraspkitError("memory_limit", f"cannot read {limit!r} (e.g. 2GB, 800MiB or auto)") from None


def table(rows: list[dict[str, Any]], slowest: int = 5) -> str:
    """The final table: counts per status, share force-closed and reachable, median Q, slowest meshes."""
    from graspkit.batching.store import OK

    counts: dict[str, int] = {}
    for r in rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    ok = [r for r in rows if r["status"] == OK]  # no-grasp rows have a result but no grasp: not in the shares
    reused = sum(bool(r.get("reused")) for r in rows)
    lines = [f"graspkit: batch: {len(rows)} mesh(es): " + ", ".join(f"{n} {s}" for s, n in sorted(counts.items()))
             + f" ({reused} reused from earlier runs)"]  # fmt: skip
    if ok:
        share = lambda k: 100.0 * sum(bool(r[k]) for r in ok) / len(ok)  # noqa: E731
        lines.append(f"  force-closed {share('force_closed'):.0f}%  reachable {share('reachable'):.0f}%  "
                     f"median Q {statistics.median(float(r['Q']) for r in ok):.4f}")  # fmt: skip
    timed = sorted((r for r in rows if r.get("seconds") is not None), key=lambda r: -float(r["seconds"]))
    if timed:
        lines.append("  slowest: " + ", ".join(f"{os.path.basename(r['path'])} {float(r['seconds']):.1f}s ({r['status']})"
                                               for r in timed[:slowest]))  # fmt: skip
    for r in rows:
        if r["status"] != OK:
            lines.append(f"  {r['status']}: {r['error']}")
    return "\n".join(lines)


__all__ = ["batch", "table"]
