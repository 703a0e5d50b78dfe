"""Performance figures of issue 7, each with its baseline measured in the same run.

    GRASPKIT_SHARED=../shared python bench/bench_search.py [--seeds 3] [--batch 10000]

Prints one table: search time per grasp (pruned vs --exhaustive, same grasps), hierarchy build
(uncached vs cached), l1_quality throughput vs a per-grasp scipy ConvexHull loop (same values),
restarts on 1 vs 2 workers, and the peak memory of a whole `graspkit run` on the 69,451-face
Stanford bunny. Ratios, not absolute times, are what to compare across machines: the machine
this runs on is shared and noisy.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from graspkit import cache, multilevel, restarts
from graspkit import mesh as meshmod
from graspkit.hierarchy import Hierarchy
from graspkit.initialize import Random
from graspkit.neighborhood import Adaptive
from graspkit.quality import FORCE_CLOSURE_TOL, L1, l1_quality, primitive_wrenches
from graspkit.reachability import Centroid


def bunny() -> Path:
    shared = os.environ.get("GRASPKIT_SHARED")
    if not shared:
        sys.exit("bench: set GRASPKIT_SHARED to the shared folder (it holds meshes/stanford-bunny.obj)")
    return Path(shared) / "meshes" / "stanford-bunny.obj"


def search_times(hierarchy, seeds: list[int], exhaustive: bool) -> tuple[list[float], list[list[int]]]:
    """Seconds and final faces of one default multilevel run per seed.

    The per-level data (wrenches, matchers) is built once beforehand, as `graspkit run` does for
    all its restarts; each run gets fresh look-up tables.
    """
    strategies = multilevel.Strategies(L1(), Centroid(), Adaptive(), Random(), exhaustive=exhaustive)
    problem = multilevel.Problem(hierarchy, strategies)
    problem.warm()
    times, faces = [], []
    for seed in seeds:
        start = multilevel.starts_for(problem, 3, seed)[0]
        t0 = time.perf_counter()
        run = multilevel.refine_multilevel(problem, start, seed)
        times.append(time.perf_counter() - t0)
        faces.append(run.faces.tolist())
    return times, faces


def build_times(path: Path) -> tuple[float, float, Hierarchy]:
    """Seconds to load, clean and coarsen the mesh and build every level's search data: from
    scratch, then from the on-disk cache (Open3D and the compiled kernels are loaded beforehand,
    see `process_start`)."""
    strategies = multilevel.Strategies(L1(), Centroid(), Adaptive(), Random())
    _load_libraries()
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["GRASPKIT_CACHE"] = tmp
        for _ in range(2):
            t0 = time.perf_counter()
            _, hierarchy, _ = cache.load_hierarchy(path, 4, 100)
            multilevel.Problem(hierarchy, strategies).warm()
            out.append(time.perf_counter() - t0)
    return out[0], out[1], hierarchy


def _load_libraries() -> None:
    """Import Open3D and load the compiled kernels: what every graspkit process pays once."""
    import open3d  # noqa: F401

    L1().for_level(np.eye(3), np.eye(3), np.zeros(3)).warm_up()
    meshmod.consistent_orientation(np.array([[0, 1, 2]]))


def process_start() -> float:
    """Seconds a fresh Python process takes to import graspkit and Open3D and load the kernels."""
    code = "import sys; sys.path.insert(0, {!r}); import bench_search; bench_search._load_libraries()"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code.format(str(Path(__file__).parent))], check=True)
    return time.perf_counter() - t0


def hull_loop(wrench_sets: np.ndarray) -> np.ndarray:
    """The baseline: scipy ConvexHull per grasp, default options."""
    out = np.zeros(len(wrench_sets))
    for i, w in enumerate(wrench_sets):
        try:
            depth = -ConvexHull(w).equations[:, -1].max()
        except QhullError:
            continue
        out[i] = depth if depth > FORCE_CLOSURE_TOL else 0.0
    return out


def restart_times(hierarchy: Hierarchy, n: int) -> tuple[float, float]:
    """Seconds for n default runs on 1 and on 2 worker processes, from one warmed problem."""
    strategies = multilevel.Strategies(L1(), Centroid(), Adaptive(), Random())
    problem = multilevel.Problem(hierarchy, strategies)
    problem.warm()
    tasks = [(multilevel.starts_for(problem, 3, s)[0], s) for s in range(100, 100 + n)]
    out = []
    for workers in (1, 2):
        t0 = time.perf_counter()
        restarts.run_all(problem, tasks, workers)
        out.append(time.perf_counter() - t0)
    return out[0], out[1]


def _spin(seed: int) -> int:
    from graspkit.bounds import separated

    sets = np.random.default_rng(seed).normal(size=(20000, 24, 6))
    for _ in range(4):
        separated(sets, 1e-7, 64)
    return seed


def machine_parallelism() -> float:
    """How much faster 2 processes finish a fixed CPU-bound numeric job than 1: this machine's ceiling."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    _spin(0)
    times = []
    for workers in (1, 2):
        t0 = time.perf_counter()
        with ProcessPoolExecutor(workers, mp_context=mp.get_context("fork")) as pool:
            list(pool.map(_spin, range(4)))
        times.append(time.perf_counter() - t0)
    return times[0] / times[1]


def peak_memory_mib(path: Path) -> float:
    """Peak resident memory of a whole uncached `graspkit run` (its own process)."""
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, GRASPKIT_CACHE=tmp)
        subprocess.run(
            [
                sys.executable,
                "-m",
                "graspkit",
                "run",
                str(path),
                "--no-cache",
                "--quiet",
                "--json",
                os.path.join(tmp, "r.json"),
            ],
            check=True,
            env=env,
        )
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3, help="grasps timed on each search path")
    ap.add_argument("--batch", type=int, default=10000, help="grasps in the l1_quality throughput batch")
    ap.add_argument("--restarts", type=int, default=32, help="runs timed on 1 and 2 workers")
    args = ap.parse_args()
    path = bunny()
    rows: list[tuple[str, str, str, str]] = []

    build, cached, hierarchy = build_times(path)
    rows.append(
        (
            "hierarchy build (load, clean, decimate, levels, per-level search data)",
            f"{build:.2f} s",
            f"cached: {cached:.2f} s",
            f"{build / cached:.1f}x",
        )
    )
    start = process_start()
    rows.append(("process start (imports incl. Open3D, compiled kernels)", f"{start:.2f} s", "once per process", ""))
    print(f"levels {hierarchy.faces_per_level}", file=sys.stderr)

    seeds = list(range(args.seeds))
    search_times(hierarchy, [99], False)  # load the JIT cache outside the timings
    fast, fast_faces = search_times(hierarchy, seeds, False)
    print("search seconds per seed: " + " ".join(f"{t:.2f}" for t in fast), file=sys.stderr)
    slow, slow_faces = search_times(hierarchy, seeds, True)
    same = fast_faces == slow_faces
    rows.append(
        (
            f"search per grasp, median of {len(seeds)} seeds",
            f"{statistics.median(fast):.2f} s",
            f"exhaustive: {statistics.median(slow):.2f} s",
            f"{statistics.median(slow) / statistics.median(fast):.1f}x, same grasps: {'yes' if same else 'NO'}",
        )
    )

    rng = np.random.default_rng(0)
    lv = hierarchy.levels[0]
    grasps = np.array([rng.choice(lv.n_faces, 3, replace=False) for _ in range(args.batch)])
    wrenches = primitive_wrenches(lv.midpoints, lv.normals, hierarchy.center)
    sets = wrenches[grasps].reshape(len(grasps), -1, 6)
    l1_quality(lv.midpoints[grasps[:100]], lv.normals[grasps[:100]], hierarchy.center)
    t0 = time.perf_counter()
    q = l1_quality(lv.midpoints[grasps], lv.normals[grasps], hierarchy.center)
    t_batch = time.perf_counter() - t0
    t0 = time.perf_counter()
    ref = hull_loop(sets)
    t_loop = time.perf_counter() - t0
    rows.append(
        (
            f"l1_quality on {args.batch} grasps",
            f"{t_batch:.2f} s",
            f"ConvexHull loop: {t_loop:.2f} s",
            f"{t_loop / t_batch:.1f}x, max |dQ| {np.abs(q - ref).max():.1e}",
        )
    )

    one, two = restart_times(hierarchy, args.restarts)
    rows.append((f"{args.restarts} restarts", f"2 workers: {two:.2f} s", f"1 worker: {one:.2f} s", f"{one / two:.2f}x"))
    ceiling = machine_parallelism()
    rows.append(("machine ceiling: fixed numeric job", "2 processes", "1 process", f"{ceiling:.2f}x"))

    peak = peak_memory_mib(path)
    rows.append(
        ("peak memory, whole uncached run", f"{peak:.0f} MiB", "limit: 1024 MiB", f"{peak / 1024:.2f} of limit")
    )

    print(f"\nmachine: {os.cpu_count()} cores, Python {sys.version.split()[0]}, numpy {np.__version__}")
    print("| figure | graspkit | baseline | ratio |\n| --- | --- | --- | --- |")
    for r in rows:
        print("| " + " | ".join(r) + " |")


if __name__ == "__main__":
    main()
