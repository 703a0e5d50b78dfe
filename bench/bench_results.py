"""What graspkit's default run costs against the paper's Alg. 1 run, in one process (issue 11).

    GRASPKIT_SHARED=../shared python bench/bench_results.py [--seeds 20] [--reach 0.5]

On the 69,451-face Stanford bunny (no fingertip model, as bench_search.py), from one warmed
problem per objective: the search seconds per run of `--objective feasible` (the default: beam,
repair) and of `--objective paper` (Alg. 1 from the same starts), their ratio, and the median Q of
the feasible (force-closed, reachable) grasps each returns. Interleaved per seed, so machine noise
hits both alike.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from graspkit import cache, multilevel, restarts
from graspkit.initialize import Random
from graspkit.neighborhood import Adaptive
from graspkit.quality import L1
from graspkit.reachability import Centroid


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--reach", type=float, default=0.5)
    parser.add_argument("--mesh", default="stanford-bunny.obj")
    args = parser.parse_args()
    shared = os.environ.get("GRASPKIT_SHARED")
    if not shared:
        sys.exit("bench: set GRASPKIT_SHARED to the shared folder (it holds the meshes)")
    _, hierarchy, _ = cache.load_hierarchy(Path(shared) / "meshes" / args.mesh, 4, 100)
    problems = {}
    for objective in ("feasible", "paper"):
        s = multilevel.Strategies(L1(), Centroid(), Adaptive(), Random(), reach=args.reach, objective=objective)
        problems[objective] = multilevel.Problem(hierarchy, s)
        problems[objective].warm()
        restarts.run_one(problems[objective], multilevel.starts_for(problems[objective], 3, 10_000)[0], 10_000)
    times: dict[str, list[float]] = {k: [] for k in problems}
    quality: dict[str, list[float]] = {k: [] for k in problems}
    for seed in range(args.seeds):
        for objective, problem in problems.items():
            start = multilevel.starts_for(problem, 3, seed)[0]
            t0 = time.perf_counter()
            run = restarts.run_one(problem, start, seed)
            times[objective].append(time.perf_counter() - t0)
            quality[objective].append(run.quality if run.feasible else 0.0)
    print(f"{args.mesh}, r = {args.reach}, {args.seeds} seeds, faces per level {hierarchy.faces_per_level}")
    print(f"{'objective':<10} {'s/run median':>12} {'s/run max':>10} {'feasible':>9} {'median Q':>9} {'max Q':>7}")
    for objective in problems:
        t, q = times[objective], np.array(quality[objective])
        print(f"{objective:<10} {statistics.median(t):>12.3f} {max(t):>10.3f} {np.mean(q > 0):>9.0%} "
              f"{np.median(q):>9.4f} {q.max():>7.4f}")  # fmt: skip
    ratio = statistics.median(times["feasible"]) / statistics.median(times["paper"])
    per_seed = np.array(times["feasible"]) / np.array(times["paper"])
    print(f"cost ratio feasible / paper: {ratio:.2f}x (median of per-seed ratios {np.median(per_seed):.2f}x)")


if __name__ == "__main__":
    main()
