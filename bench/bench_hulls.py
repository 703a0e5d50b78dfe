"""What enumerating a three-contact hull's facets (`quality.cone_hull`, `bounds.cone_facets`) costs
against Qhull (`quality.hull_arrays`), per hull, with the same Q.

    GRASPKIT_SHARED=../shared python bench/bench_hulls.py [--grasps 400] [--mesh stanford-bunny.obj]

Grasps as the search meets them: every level-0 grasp whose hull default runs (seeds 0-3) computed,
with their cone-edge wrenches for k = 4, 8 and 16 edges. Both routes on the same grasps, interleaved in
blocks, wall seconds per hull (the median of 5 blocks); also how many facet rows each returns
(Qhull's triangulation gives several per facet through a whole cone polygon) and the largest Q
difference (Qhull's joggle moves facets by about 1e-10).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from graspkit import cache, multilevel, quality, restarts
from graspkit.initialize import Random
from graspkit.neighborhood import Adaptive
from graspkit.reachability import Centroid


def searched_wrench_sets(hierarchy: Any, edges: int, count: int) -> list[np.ndarray]:
    """Up to `count` wrench sets (3, k, 6) whose hulls default runs (seeds 0-3, r = 0.5) asked for."""
    strategies = multilevel.Strategies(quality.L1(edges=edges), Centroid(), Adaptive(), Random(), reach=0.5)
    problem = multilevel.Problem(hierarchy, strategies)
    seen: list[np.ndarray] = []
    real = quality.cone_hull

    def recording(wrenches: np.ndarray) -> Any:
        seen.append(np.array(wrenches))
        return real(wrenches)

    quality.cone_hull = recording
    try:
        for seed in range(4):
            restarts.run_one(problem, multilevel.starts_for(problem, 3, seed)[0], seed)
    finally:
        quality.cone_hull = real
    return seen[:count]


def depth(entry: tuple[np.ndarray, np.ndarray] | None) -> float:
    """Q from (equations, simplices): the smallest facet offset, 0 unless positive."""
    return 0.0 if entry is None else max(0.0, float(-entry[0][:, -1].max()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grasps", type=int, default=400, help="most hulls timed per cone size")
    parser.add_argument("--mesh", default="stanford-bunny.obj")
    args = parser.parse_args()
    shared = os.environ.get("GRASPKIT_SHARED")
    if not shared:
        sys.exit("bench: set GRASPKIT_SHARED to the shared folder (it holds the meshes)")
    _, hierarchy, _ = cache.load_hierarchy(Path(shared) / "meshes" / args.mesh, 4, 100)
    print(f"{args.mesh}: the hulls of 4 default runs, wall seconds per hull, median of 5 interleaved blocks")
    for edges in (4, 8, 16):
        sets = searched_wrench_sets(hierarchy, edges, args.grasps)
        times: dict[str, list[float]] = {"enumerated": [], "Qhull": []}
        for block in range(5):
            for name in ("enumerated", "Qhull") if block % 2 else ("Qhull", "enumerated"):
                t0 = time.perf_counter()
                if name == "enumerated":
                    ours = [quality.cone_hull(w) for w in sets]
                else:
                    theirs = [quality.hull_arrays(w.reshape(-1, 6)) for w in sets]
                times[name].append((time.perf_counter() - t0) / len(sets))
        ours_s, theirs_s = statistics.median(times["enumerated"]), statistics.median(times["Qhull"])
        d_q = max(abs(depth(a) - depth(b)) for a, b in zip(ours, theirs, strict=True))
        closed = sum(depth(b) > quality.FORCE_CLOSURE_TOL for b in theirs)
        sets_n = len(sets)
        rows_ours = statistics.median(0 if a is None else len(a[0]) for a in ours)
        rows_theirs = statistics.median(0 if b is None else len(b[0]) for b in theirs)
        print(
            f"k = {edges:>2}: enumerated {ours_s * 1e6:7.1f} us  Qhull {theirs_s * 1e6:7.1f} us  "
            f"{theirs_s / ours_s:.1f}x  facet rows {rows_ours:.0f} vs {rows_theirs:.0f}  "
            f"force-closed {closed}/{sets_n}  max |dQ| {d_q:.1e}"
        )


if __name__ == "__main__":
    main()
