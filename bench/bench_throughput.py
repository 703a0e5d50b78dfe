"""Grasps per core-hour on the shared meshes: the figure a dataset user plans with (issue 16, target 3).

    GRASPKIT_SHARED=../shared python bench/bench_throughput.py [--restarts 32] [--meshes a.off b.obj]

Per mesh, one process and one core: `graspkit.synthesize(mesh, restarts=N, workers=1)` with the
default options (fingertip model on), after a first call has cached the hierarchy and the
fingertip masks, as a dataset run meets every mesh after the first pass. Reported: the whole
call's seconds, seconds per grasp (call / N: every strand of the beam, the repair and the result
included) and grasps per core-hour = N / call * 3600 (what `graspkit batch` on one core would
deliver per mesh of that kind), plus the share of feasible grasps.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import graspkit

MESHES = ["bunny.off", "stanford-bunny.obj", "dinopet.off", "octopus.off", "cow.off", "teapot.off"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--restarts", type=int, default=32)
    ap.add_argument("--meshes", nargs="+", default=MESHES)
    args = ap.parse_args()
    shared = os.environ.get("GRASPKIT_SHARED")
    if not shared:
        sys.exit("bench_throughput: set GRASPKIT_SHARED to the shared folder (its meshes/ are used)")
    print(f"--restarts {args.restarts}, one core, cached hierarchy and fingertip masks, default options")
    print(f"{'mesh':<20} {'faces':>7} {'s/grasp':>8} {'call s':>7} {'grasps/core-h':>14} {'feasible':>9}")
    total = []
    for name in args.meshes:
        path = Path(shared) / "meshes" / name
        graspkit.synthesize(path, workers=1)  # fills the caches
        t0 = time.perf_counter()
        res = graspkit.synthesize(path, restarts=args.restarts, workers=1)
        call = time.perf_counter() - t0
        per = call / args.restarts
        rate = args.restarts / call * 3600
        total.append(rate)
        feasible = sum(r.feasible for r in res.runs) / len(res.runs)
        print(f"{name:<20} {res.doc['mesh']['faces_per_level'][0]:>7} {per:>8.3f} {call:>7.1f} {rate:>14.0f} "
              f"{feasible:>8.0%}")  # fmt: skip
    print(f"median over meshes: {statistics.median(total):.0f} grasps per core-hour "
          f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")  # fmt: skip


if __name__ == "__main__":
    main()
