"""What the bounds kernel's facet descents and move-to-front walk buy, and what the default run
costs against the Alg. 1 run the cost bound of issue 11 was set against (0.29-0.30 s on the 69k
bunny).

    GRASPKIT_SHARED=../shared python bench/bench_kernel.py [--seeds 12] [--reach 0.5] [--against ../main]

The baselines are the kernel as it was before, switched by its own arguments: the same
transferred-facet bounds with every candidate's walk in the fixed order (most binding anchor facet
first; `move_to_front=False`, no descents), and the move-to-front walk without descents
(`descend_after=-1`); both with the search's hulls from Qhull, as they were then (not the
enumerated facets of `quality.cone_hull`). `--against DIR` also runs another checkout's code (its graspkit imported into
this process beside this one's, on the same hierarchy): the whole of a previous version, not just
its kernel. Interleaved per seed in one process, CPU seconds, on the 69,451-face Stanford bunny
without the fingertip model: Alg. 1 runs (`--objective paper`) and default runs with each, plus
whether the grasps are the same with every variant, and the exact hulls (evaluations) per run.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import statistics
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from graspkit import bounds, cache, quality

#: the modules a run needs, imported from a checkout
NEEDED = (
    "graspkit.multilevel",
    "graspkit.restarts",
    "graspkit.initialize",
    "graspkit.neighborhood",
    "graspkit.quality",
    "graspkit.reachability",
)


def fixed_order_bounds(*args: np.ndarray) -> np.ndarray:
    """The kernel with every candidate's walk in the given facet order, no descents (the first baseline)."""
    return bounds.transferred_facet_bounds(*args[:5], False, -1)


def walk_only_bounds(*args: np.ndarray) -> np.ndarray:
    """The move-to-front walk without descents (the kernel before them: the second baseline)."""
    return bounds.transferred_facet_bounds(*args[:5], True, -1)


def qhull_hull(wrenches: np.ndarray) -> Any:
    """The search's hull as it was before `quality.cone_hull`: Qhull's triangulated facets."""
    return quality.hull_arrays(np.ascontiguousarray(wrenches.reshape(-1, 6)))


def _graspkit_modules() -> dict[str, ModuleType]:
    return {n: m for n, m in sys.modules.items() if n == "graspkit" or n.startswith("graspkit.")}


def load_checkout(root: Path) -> dict[str, ModuleType]:
    """Another checkout's graspkit modules, imported beside this process's own ones.

    Its modules hold their own graspkit imports; `using` puts them in `sys.modules` while they
    run, for the imports they make inside functions."""
    ours = _graspkit_modules()
    for name in ours:
        del sys.modules[name]
    sys.path.insert(0, str(root))
    try:
        for name in NEEDED:
            importlib.import_module(name)
        theirs = _graspkit_modules()
    finally:
        sys.path.remove(str(root))
        for name in _graspkit_modules():
            del sys.modules[name]
        sys.modules.update(ours)
    if not str(Path(theirs["graspkit.multilevel"].__file__ or "")).startswith(str(root.resolve())):
        sys.exit(f"bench: {root} did not provide graspkit")
    return theirs


@contextlib.contextmanager
def using(modules: dict[str, ModuleType] | None) -> Iterator[None]:
    """`sys.modules` holds `modules` (a checkout's graspkit) instead of ours, if given."""
    if modules is None:
        yield
        return
    ours = _graspkit_modules()
    sys.modules.update(modules)
    try:
        yield
    finally:
        sys.modules.update(ours)


def problem_for(mods: dict[str, ModuleType], hierarchy: Any, objective: str, reach: float) -> Any:
    """A warmed multilevel.Problem built from the given graspkit modules."""
    ml = mods["graspkit.multilevel"]
    strategies = ml.Strategies(
        mods["graspkit.quality"].L1(),
        mods["graspkit.reachability"].Centroid(),
        mods["graspkit.neighborhood"].Adaptive(),
        mods["graspkit.initialize"].Random(),
        reach=reach,
        objective=objective,
    )
    problem = ml.Problem(hierarchy, strategies)
    problem.warm()
    return problem


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=12)
    parser.add_argument("--reach", type=float, default=0.5)
    parser.add_argument("--mesh", default="stanford-bunny.obj")
    parser.add_argument("--against", type=Path, help="another checkout whose code to time in the same process")
    args = parser.parse_args()
    shared = os.environ.get("GRASPKIT_SHARED")
    if not shared:
        sys.exit("bench: set GRASPKIT_SHARED to the shared folder (it holds the meshes)")
    today, today_hull = quality.transferred_facet_bounds, quality.cone_hull
    _, hierarchy, _ = cache.load_hierarchy(Path(shared) / "meshes" / args.mesh, 4, 100)
    for module in NEEDED:
        importlib.import_module(module)
    ours = _graspkit_modules()
    theirs = load_checkout(args.against) if args.against else None
    # name: (objective, kernel swapped into this checkout's quality module, or another checkout)
    cases: dict[str, tuple[str, Callable[..., np.ndarray] | None, dict[str, ModuleType] | None]] = {}
    for objective, label in (("paper", "Alg. 1"), ("feasible", "default")):
        if objective == "paper":
            cases[f"{label}, fixed-order walk"] = (objective, fixed_order_bounds, None)
        cases[f"{label}, move-to-front"] = (objective, walk_only_bounds, None)
        if theirs is not None:
            cases[f"{label}, {args.against}"] = (objective, None, theirs)
        cases[f"{label}, this version"] = (objective, None, None)
    problems = {}
    for name, (objective, _, mods) in cases.items():
        with using(mods):
            problems[name] = problem_for(mods or ours, hierarchy, objective, args.reach)

    def run(name: str, seed: int) -> tuple[float, Any]:
        objective, kernel, mods = cases[name]
        ml = (mods or ours)["graspkit.multilevel"]
        # one run: restarts.run_one (multilevel.run_one in checkouts before the default run had its module)
        run_one = getattr((mods or ours)["graspkit.restarts"], "run_one", None) or ml.run_one
        if kernel is not None:
            quality.transferred_facet_bounds, quality.cone_hull = kernel, qhull_hull
        try:
            with using(mods):
                problem = problems[name]
                t0 = time.process_time()
                out = run_one(problem, ml.starts_for(problem, 3, seed)[0], seed)
                return time.process_time() - t0, out
        finally:
            quality.transferred_facet_bounds, quality.cone_hull = today, today_hull

    for name in cases:
        run(name, 10_000)
    times: dict[str, list[float]] = {k: [] for k in cases}
    grasps: dict[str, list[list[int]]] = {k: [] for k in cases}
    hulls: dict[str, list[int]] = {k: [] for k in cases}
    load = os.getloadavg()[0]
    for seed in range(args.seeds):
        for name in list(cases) if seed % 2 else list(cases)[::-1]:
            t, out = run(name, seed)
            times[name].append(t)
            grasps[name].append(sorted(out.faces.tolist()))
            hulls[name].append(out.evaluations)
    load = f"{load:.2f}-{os.getloadavg()[0]:.2f}"
    print(f"{args.mesh}, r = {args.reach}, {args.seeds} seeds, CPU seconds per run, interleaved, load {load}")
    for label in ("Alg. 1", "default"):
        names = [n for n in cases if n.startswith(label)]
        now = statistics.median(times[names[-1]])
        for name in names:
            med = statistics.median(times[name])
            print(f"{name:<36} median {med:.3f} s  mean {statistics.mean(times[name]):.3f} s  "
                  f"max {max(times[name]):.3f} s  {med / now:.2f}x this version  "
                  f"{statistics.mean(hulls[name]):.1f} hulls per run")  # fmt: skip
        print(f"{label}: same grasps with every variant: {all(grasps[n] == grasps[names[0]] for n in names)}")


if __name__ == "__main__":
    main()
