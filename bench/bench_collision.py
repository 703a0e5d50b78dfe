"""Cost of the per-level fingertip feasibility masks on the 69,451-face Stanford bunny.

Usage: GRASPKIT_SHARED=/path/to/shared python bench/bench_collision.py [--levels 4] [--radius 0.05]

Prints, for a sphere and a capsule fingertip, the seconds to build the fcl BVH, to check every
level-0 face (prefilter + fcl for the undecided) and to derive each coarse level's mask, the
infeasible face counts, and for comparison the cost of fcl on every level-0 face and whether the
verdicts agree.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from graspkit import collision as col
from graspkit import hierarchy as hier
from graspkit import mesh as meshmod


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--levels", type=int, default=4, help="coarsening steps (default 4)")
    parser.add_argument("--radius", type=float, default=col.DEFAULT_RADIUS, help="fingertip radius, normalised")
    parser.add_argument("--length", type=float, default=0.1, help="capsule length, normalised (default 0.1)")
    parser.add_argument("--no-exact", action="store_true", help="skip the fcl-on-every-face comparison")
    args = parser.parse_args()
    shared = os.environ.get("GRASPKIT_SHARED")
    if not shared:
        print("bench_collision: error: set GRASPKIT_SHARED to the shared data directory", file=sys.stderr)
        return 2
    path = Path(shared) / "meshes" / "stanford-bunny.obj"
    if not path.exists():
        print(f"bench_collision: error: {path}: no such file", file=sys.stderr)
        return 2
    t = time.perf_counter()
    mesh = meshmod.load(path)
    h = hier.build(mesh, steps=args.levels)
    print(f"mesh {path.name}: {h.faces_per_level} faces per level (load + hierarchy {time.perf_counter() - t:.2f} s)")
    lv0 = h.levels[0]
    t = time.perf_counter()
    model = col.ObjectModel(lv0.vertices, lv0.faces)
    print(f"fcl BVH of level 0: {time.perf_counter() - t:.3f} s")
    model.distances(lv0.midpoints[:1])  # build the distance scene outside the timings
    for finger in (col.Fingertip(args.radius), col.Fingertip(args.radius, args.length)):
        feas = col.level_masks(h, finger, model)
        print(
            f"{finger.kind} r={finger.radius} L={finger.length}: level 0 ({lv0.n_faces} faces, "
            f"{model.fcl_queries} left to fcl by the prefilter) {feas.seconds[0]:.2f} s; coarse levels "
            + ", ".join(f"{s:.3f} s" for s in feas.seconds[1:])
            + f"; total {sum(feas.seconds):.2f} s; infeasible per level {feas.infeasible_per_level}"
        )
        if not args.no_exact:
            t = time.perf_counter()
            exact = ~model.collides(lv0.midpoints, lv0.normals, finger, prefilter=False)
            dt = time.perf_counter() - t
            same = (
                "identical" if (exact == feas.allowed[0]).all() else f"{int((exact != feas.allowed[0]).sum())} differ"
            )
            print(f"  fcl on every level-0 face: {dt:.2f} s ({dt / lv0.n_faces * 1e6:.0f} us/face); verdicts {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
