"""Benchmark `graspkit batch`: meshes per minute of a shell loop of `graspkit run` (a process
per mesh) against `batch` on a LocalCluster of 1 and 2 workers, the engine's per-task overhead
and the peak memory per worker and per search process.

    python bench/bench_batch.py [--meshes 40] [--loop 0] [--levels 3] [--out /tmp/bench-batch] [--no-plain]

The meshes are generated shapes (beans, spheres, boxes of several sizes) plus the shared meshes
($GRASPKIT_SHARED/meshes) when available. Each configuration starts from an empty hierarchy
cache. The shell loop runs the same meshes (or the first --loop), paying Python start per mesh.
Unless --no-plain, the same searches also run from 1 and 2 plain forked processes without Dask:
what the workload itself gets from a second core, against which batch's 2 over 1 is judged.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

import graspkit  # noqa: E402
from graspkit import shapes  # noqa: E402


def make_meshes(folder: Path, n: int) -> list[str]:
    """`n` meshes: the shared ones first, then generated shapes of varied size and proportion."""
    folder.mkdir(parents=True, exist_ok=True)
    paths: list[str] = []
    shared = Path(os.environ.get("GRASPKIT_SHARED", "/work/shared")) / "meshes"
    if shared.is_dir():
        paths += sorted(str(p) for p in shared.iterdir() if p.suffix in (".off", ".obj", ".ply", ".stl"))
    i = 0
    while len(paths) < n:
        kind = i % 3
        if kind == 0:
            v, f = shapes.bean(2 + i % 2)
            v = v * (1.0 + 0.1 * i, 1.0, 1.0 - 0.01 * i)
        elif kind == 1:
            v, f = shapes.icosphere(2 + i % 2)
            v = v * (1.0 + 0.05 * i, 1.0, 0.7)
        else:
            v, f = shapes.box((1.0 + 0.1 * i, 1.0, 0.5 + 0.02 * i), divisions=3 + i % 4)
        p = folder / f"gen{i:03d}.off"
        shapes.write_off(str(p), v, f)
        paths.append(str(p))
        i += 1
    return paths[:n]


def shell_loop(paths: list[str], levels: int, cache: Path) -> float:
    """Seconds for `graspkit run` once per mesh, one process each (what a shell loop does)."""
    env = {**os.environ, "GRASPKIT_CACHE": str(cache), "PYTHONPATH": str(REPO)}
    t0 = time.perf_counter()
    for p in paths:
        subprocess.run([sys.executable, "-m", "graspkit", "run", p, "--levels", str(levels), "--workers", "1", "-q"],
                       check=False, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    return time.perf_counter() - t0


def on_cluster(paths: list[str], levels: int, workers: int, out: Path, cache: Path) -> dict[str, float]:
    """Wall time, task seconds and memory of one batch on a fresh LocalCluster of `workers`: the one
    `graspkit batch --workers N` starts (`engine.connect`), started before the clock runs."""
    import psutil

    from graspkit.batching import engine

    t_start = time.perf_counter()
    with engine.connect(workers=workers, dashboard=False) as client:
        client.wait_for_workers(workers)
        started = time.perf_counter() - t_start
        t0 = time.perf_counter()
        rows = graspkit.batch.batch(paths, out, client=client, cache_dir=cache, levels=levels)
        wall = time.perf_counter() - t0
        worker_mb = client.run(lambda: psutil.Process().memory_info().rss / 2**20)
    ok = [r for r in rows if r["status"] == "ok"]
    busy = sum(float(r["seconds"]) for r in rows if r.get("seconds") is not None)
    return {
        "started": started,
        "wall": wall,
        "ok": len(ok),
        "failed": len(rows) - len(ok),
        "busy": busy,
        "cpu": sum(float(r["cpu_seconds"]) for r in ok),
        "per_worker": sorted(
            sum(float(r["seconds"]) for r in ok if r["worker"] == w) for w in {r["worker"] for r in ok}
        ),
        "ok_busy": sum(float(r["seconds"]) for r in ok),
        "overhead": (wall * workers - busy) / len(rows),
        "worker_mb": max(worker_mb.values()),
        "search_peak_mb": max(float(r["peak_mb"]) for r in ok),
        "search_median_mb": statistics.median(float(r["peak_mb"]) for r in ok),
    }


def _plain_worker(paths, levels, out, queue, results, start) -> None:  # type: ignore[no-untyped-def]
    from graspkit.batching import store, task
    from graspkit.settings import Settings

    s = Settings().replace(levels=levels)
    task._preload(s)  # warm, as a batch worker is before its first search
    start.wait()
    while (p := queue.get()) is not None:
        results.put(task.run(task.Spec(p, store.result_name(p), p, s, out)))
    results.put(None)


def plain(paths: list[str], levels: int, procs: int, out: Path, cache: Path) -> dict[str, float]:
    """The same searches (a forked, single-threaded search process per mesh, as a batch task runs
    them) from `procs` warmed processes pulling larger files first from a queue, without Dask:
    what this machine gives the workload itself on `procs` cores, warm-up not timed."""
    import multiprocessing as mp

    from graspkit.batching import store

    os.environ["GRASPKIT_CACHE"] = str(cache)
    st = store.Store(out).create()
    ctx = mp.get_context("fork")
    queue, results, start = ctx.Queue(), ctx.Queue(), ctx.Barrier(procs + 1)
    for p in sorted(paths, key=lambda p: -os.path.getsize(p)):
        queue.put(p)
    for _ in range(procs):
        queue.put(None)
    workers = [ctx.Process(target=_plain_worker, args=(paths, levels, st.out, queue, results, start))
               for _ in range(procs)]  # fmt: skip
    for w in workers:
        w.start()
    start.wait()
    t0 = time.perf_counter()
    rows, ended = [], 0
    while ended < procs:
        row = results.get()
        if row is None:
            ended += 1
        else:
            rows.append(row)
    wall = time.perf_counter() - t0
    for w in workers:
        w.join()
    del os.environ["GRASPKIT_CACHE"]
    ok = [r for r in rows if r["status"] == "ok"]
    return {"wall": wall, "ok": len(ok), "busy": sum(float(r["seconds"]) for r in ok),
            "cpu": sum(float(r["cpu_seconds"]) for r in ok)}  # fmt: skip


def _spin(_: int) -> float:
    t0 = time.perf_counter()
    x = 0
    for i in range(6_000_000):
        x += i * i % 7
    return time.perf_counter() - t0


def calibrate() -> float:
    """Speed-up of a fixed CPU job on 2 processes over 1 right now: what the second core gives."""
    import multiprocessing as mp

    one = _spin(0)
    t0 = time.perf_counter()
    with mp.get_context("fork").Pool(2) as pool:
        pool.map(_spin, [0, 1])
    return 2 * one / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", type=int, default=40)
    ap.add_argument("--loop", type=int, default=0, help="meshes for the shell loop (0: all, the same as batch)")
    ap.add_argument("--levels", type=int, default=3)
    ap.add_argument("--out", default="/tmp/bench-batch")
    ap.add_argument("--no-plain", action="store_true", help="skip the same searches without Dask on 1 and 2 processes")
    a = ap.parse_args()
    root = Path(a.out)
    shutil.rmtree(root, ignore_errors=True)
    paths = make_meshes(root / "meshes", a.meshes)
    print(f"{len(paths)} meshes, --levels {a.levels}, fingertip checks on; {os.cpu_count()} cores; "
          f"load average {os.getloadavg()[0]:.1f} at start", flush=True)  # fmt: skip
    print(f"calibration: a fixed CPU job runs {calibrate():.2f}x faster on 2 processes than on 1", flush=True)
    looped = paths[: a.loop or len(paths)]
    loop = shell_loop(looped, a.levels, root / "cache-loop")
    loop_rate = len(looped) / loop * 60
    print(f"shell loop of `graspkit run`: {len(looped)} meshes in {loop:.1f}s = {loop_rate:.1f} meshes/min",
          flush=True)  # fmt: skip
    rates = {}
    for w in (1, 2):
        r = on_cluster(paths, a.levels, w, root / f"out{w}", root / f"cache{w}")
        rates[w] = len(paths) / r["wall"] * 60
        print(f"batch, {w} worker(s) (cluster started in {r['started']:.1f}s): {len(paths)} meshes ({r['ok']} ok, {r['failed']} failed) in {r['wall']:.1f}s = "
              f"{rates[w]:.1f} meshes/min; engine overhead {r['overhead']:.2f}s per task; worker process "
              f"{r['worker_mb']:.0f} MiB, search process peak {r['search_peak_mb']:.0f} MiB "
              f"(median {r['search_median_mb']:.0f}); searches: {r['ok_busy']:.1f}s wall, {r['cpu']:.1f}s CPU "
              f"({r['cpu'] / r['ok_busy']:.2f} CPU per wall), per worker " + " / ".join(f"{x:.1f}s" for x in r["per_worker"]),
              flush=True)  # fmt: skip
    if not a.no_plain:
        plain_rates = {}
        for n in (1, 2):
            r = plain(paths, a.levels, n, root / f"plain-out{n}", root / f"plain-cache{n}")
            plain_rates[n] = len(paths) / r["wall"] * 60
            print(f"without Dask, {n} process(es): {r['ok']} ok in {r['wall']:.1f}s = {plain_rates[n]:.1f} meshes/min; "
                  f"searches {r['busy']:.1f}s wall, {r['cpu']:.1f}s CPU", flush=True)  # fmt: skip
        print(f"without Dask, 2 over 1 process: {plain_rates[2] / plain_rates[1]:.2f}x (what the workload itself "
              f"gets from the second core; batch's warm-up is timed, this one's is not)", flush=True)  # fmt: skip
    print(f"calibration at the end: {calibrate():.2f}x on 2 processes", flush=True)
    print(f"speed-up 2 over 1 worker: {rates[2] / rates[1]:.2f}x; 1 worker over the shell loop: "
          f"{rates[1] / loop_rate:.2f}x; load average {os.getloadavg()[0]:.1f} at the end")  # fmt: skip


if __name__ == "__main__":
    main()
