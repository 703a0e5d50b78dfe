"""No slow cases (issue 16, part 2): the spread of search time over seeds, and meshes without any
force-closed grasp.

    GRASPKIT_SHARED=../shared python bench/bench_slow_cases.py [--seeds 50] [--mesh bunny.off ...]

1. A 112-face open spherical cap (`shapes.spherical_cap`, no grasp on it is force-closed): one
   default run (fingertip model on, seeds 0-4) without the infeasibility proof (the code path before
   it, `Problem(prove=False)`) and with it, in this process: search seconds, Qhull hulls, the result.
2. Every shared mesh at r = 0.5 and 0.33, seeds 0..N-1, default run (`--objective feasible`,
   adaptive, fingertip model on, one process): median and max search seconds per seed, and the
   max / median ratio. CPU seconds of this process (`time.process_time`, BLAS limited to one
   thread) are the figure, since the machine is shared; wall seconds are printed beside them.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from graspkit import cache, collision, multilevel, quality, restarts
from graspkit.initialize import Random
from graspkit.neighborhood import Adaptive
from graspkit.quality import L1
from graspkit.reachability import Centroid
from graspkit.shapes import spherical_cap, write_off


def make_problem(path: str | Path, reach: float, prove: bool = True) -> multilevel.Problem:
    """A warmed default problem with the default fingertip model, as `graspkit run` builds it."""
    _, hierarchy, _ = cache.load_hierarchy(path, 4, 100)
    feas = collision.level_masks(hierarchy, collision.Fingertip(collision.DEFAULT_RADIUS, 0.0))
    strategies = multilevel.Strategies(
        L1(), Centroid(), Adaptive(), collision.FilteredInitializer(Random()), reach=reach
    )
    problem = multilevel.Problem(hierarchy, strategies, feas.allowed, feas.grasp_filter, prove=prove)
    problem.warm()
    return problem


def timed_seed(problem: multilevel.Problem, seed: int, contacts: int = 3) -> tuple[float, float, multilevel.Run]:
    """CPU and wall seconds of one seed's run (the first start of the initialiser)."""
    start = multilevel.starts_for(problem, contacts, seed)[0]
    c0, w0 = time.process_time(), time.perf_counter()
    run = restarts.run_one(problem, start, seed)
    return time.process_time() - c0, time.perf_counter() - w0, run


class HullCounter:
    """Counts Qhull calls made through graspkit.quality.convex_hull and hull_arrays (the search's
    hulls) while active."""

    NAMES = ("convex_hull", "hull_arrays")

    def __init__(self) -> None:
        self.calls = 0
        self._inner = {name: getattr(quality, name) for name in self.NAMES}

    def __enter__(self) -> HullCounter:
        def counting(inner: Callable[[np.ndarray], object]) -> Callable[[np.ndarray], object]:
            def counted(wrenches: np.ndarray) -> object:
                self.calls += 1
                return inner(wrenches)

            return counted

        for name, inner in self._inner.items():
            setattr(quality, name, counting(inner))
        return self

    def __exit__(self, *exc: object) -> None:
        for name, inner in self._inner.items():
            setattr(quality, name, inner)


def cap_case(seeds: int = 5) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "cap.off")
        v, f = spherical_cap()
        write_off(path, v, f)
        print(f"open spherical cap, {len(f)} faces, seeds 0-{seeds - 1}, fingertip model on, r = 0.5")
        print(f"{'m':>2} {'path':<20} {'cpu s/run':>9} {'max':>6} {'hulls/run':>9} {'Q':>4}  infeasible")
        for contacts in (3, 4):
            for prove in (False, True):
                problem = make_problem(path, 0.5, prove)
                cpu, hulls, runs = [], [], []
                for seed in range(seeds):
                    with HullCounter() as counter:
                        c, _, run = timed_seed(problem, seed, contacts)
                    cpu.append(c)
                    hulls.append(counter.calls)
                    runs.append(run)
                label = "with the proof" if prove else "without (old path)"
                reason = runs[0].infeasible["proof"] if runs[0].infeasible else "-"
                print(f"{contacts:>2} {label:<20} {np.median(cpu):>9.3f} {max(cpu):>6.3f} {np.median(hulls):>9.0f} "
                      f"{max(r.quality for r in runs):>4.1f}  {reason}")  # fmt: skip
        print()


def spread(meshes: list[Path], seeds: int) -> None:
    print(f"default run, fingertip model on, seeds 0-{seeds - 1}: search seconds per seed (CPU; wall)")
    print(f"{'mesh':<20} {'r':>5} {'median':>7} {'max':>7} {'ratio':>6} {'slowest':>7} {'wall med':>8} "
          f"{'wall max':>8} {'evals med/max':>13}")  # fmt: skip
    for path in meshes:
        for reach in (0.5, 0.33):
            problem = make_problem(path, reach)
            timed_seed(problem, 10_000)  # first-run costs (look-up structures) outside the figures
            rows = [timed_seed(problem, seed) for seed in range(seeds)]
            cpu = np.array([r[0] for r in rows])
            wall = np.array([r[1] for r in rows])
            ev = np.array([r[2].evaluations for r in rows])
            med = float(np.median(cpu))
            print(f"{path.name:<20} {reach:>5} {med:>7.3f} {cpu.max():>7.3f} {cpu.max() / med:>6.2f} "
                  f"{int(cpu.argmax()):>7} {np.median(wall):>8.3f} {wall.max():>8.3f} "
                  f"{int(np.median(ev)):>6}/{ev.max():<6}", flush=True)  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--mesh", action="append", help="a file name in $GRASPKIT_SHARED/meshes (repeatable)")
    parser.add_argument("--cap-only", action="store_true")
    args = parser.parse_args()
    threadpool_limits(1)
    cap_case()
    if args.cap_only:
        return
    shared = os.environ.get("GRASPKIT_SHARED")
    if not shared:
        sys.exit("bench: set GRASPKIT_SHARED to the shared folder (it holds the meshes)")
    folder = Path(shared) / "meshes"
    names = args.mesh or sorted(p.name for p in folder.iterdir() if p.suffix in (".off", ".obj"))
    spread([folder / n for n in names], args.seeds)


if __name__ == "__main__":
    main()
