"""What the bounds kernel's facet descents and move-to-front walk buy, and what the default run
costs against the Alg. 1 run the cost bound of issue 11 was set against (0.29-0.30 s on the 69k
bunny).

    GRASPKIT_SHARED=../shared python bench/bench_kernel.py [--seeds 12] [--reach 0.5]

The baselines are the kernel as it was before, switched by its own arguments: the same
transferred-facet bounds with every candidate's walk in the fixed order (most binding anchor facet
first; `move_to_front=False`, no descents), and the move-to-front walk without descents
(`descend=False`). Interleaved per seed in one process, CPU seconds, on the 69,451-face Stanford
bunny without the fingertip model: an Alg. 1 run (`--objective paper`) with each kernel, and a
default run with today's and with the kernel before the descents, plus whether the grasps are
the same with every kernel, and the exact hulls (evaluations) per run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from graspkit import bounds, cache, multilevel, quality
from graspkit.initialize import Random
from graspkit.neighborhood import Adaptive
from graspkit.quality import L1
from graspkit.reachability import Centroid


def fixed_order_bounds(*args: np.ndarray) -> np.ndarray:
    """The kernel with every candidate's walk in the given facet order, no descents (the first baseline)."""
    return bounds.transferred_facet_bounds(*args[:5], False, False)


def walk_only_bounds(*args: np.ndarray) -> np.ndarray:
    """The move-to-front walk without descents (the kernel before them: the second baseline)."""
    return bounds.transferred_facet_bounds(*args[:5], True, False)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=12)
    parser.add_argument("--reach", type=float, default=0.5)
    parser.add_argument("--mesh", default="stanford-bunny.obj")
    args = parser.parse_args()
    shared = os.environ.get("GRASPKIT_SHARED")
    if not shared:
        sys.exit("bench: set GRASPKIT_SHARED to the shared folder (it holds the meshes)")
    today = quality.transferred_facet_bounds
    _, hierarchy, _ = cache.load_hierarchy(Path(shared) / "meshes" / args.mesh, 4, 100)
    problems = {}
    for objective in ("paper", "feasible"):
        s = multilevel.Strategies(L1(), Centroid(), Adaptive(), Random(), reach=args.reach, objective=objective)
        problems[objective] = multilevel.Problem(hierarchy, s)
        problems[objective].warm()
    cases = {"Alg. 1, fixed-order walk": ("paper", fixed_order_bounds),
             "Alg. 1, move-to-front": ("paper", walk_only_bounds), "Alg. 1, descents": ("paper", today),
             "default, move-to-front": ("feasible", walk_only_bounds), "default, descents": ("feasible", today)}  # fmt: skip

    def run(name: str, seed: int) -> tuple[float, multilevel.Run]:
        objective, kernel = cases[name]
        quality.transferred_facet_bounds = kernel
        try:
            problem = problems[objective]
            t0 = time.process_time()
            out = multilevel.run_one(problem, multilevel.starts_for(problem, 3, seed)[0], seed)
            return time.process_time() - t0, out
        finally:
            quality.transferred_facet_bounds = today

    for name in cases:
        run(name, 10_000)
    times: dict[str, list[float]] = {k: [] for k in cases}
    grasps: dict[str, list[list[int]]] = {k: [] for k in cases}
    hulls: dict[str, list[int]] = {k: [] for k in cases}
    for seed in range(args.seeds):
        for name in list(cases) if seed % 2 else list(cases)[::-1]:
            t, out = run(name, seed)
            times[name].append(t)
            grasps[name].append(sorted(out.faces.tolist()))
            hulls[name].append(out.evaluations)
    base = "Alg. 1, fixed-order walk"
    ref = statistics.median(times[base])
    print(
        f"{args.mesh}, r = {args.reach}, {args.seeds} seeds, CPU seconds per run, interleaved, load {os.getloadavg()[0]:.2f}"
    )
    for name in cases:
        med = statistics.median(times[name])
        print(f"{name:<24} median {med:.3f} s  max {max(times[name]):.3f} s  x{med / ref:.2f} of the fixed-order walk  "
              f"{statistics.mean(hulls[name]):.1f} hulls per run")  # fmt: skip
    for objective, names in (("Alg. 1", [n for n in cases if n.startswith("Alg")]),
                             ("default", [n for n in cases if n.startswith("default")])):  # fmt: skip
        same = all(grasps[n] == grasps[names[0]] for n in names)
        before, now = (statistics.median(times[n]) for n in names[-2:])
        print(
            f"{objective}: descents {before / now:.2f}x faster than the move-to-front walk alone, same grasps: {same}"
        )


if __name__ == "__main__":
    main()
