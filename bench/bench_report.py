"""Wall time of `graspkit report` with the renderer's children one after another against side by side.

    python bench/bench_report.py [--mesh meshes/bean.off] [--repeats 2] [--renderer open3d]

Runs graspkit once on the mesh (cached), then writes its report `--repeats` times each way,
alternating, in this process: with `render.MAX_RENDER_WORKERS` = 1 (one child at a time) and with
the default (one per usable core, at most 4). Prints the median wall seconds of each and their ratio.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", default=str(Path(__file__).resolve().parent.parent / "meshes" / "bean.off"))
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--renderer", default="open3d")
    a = ap.parse_args()
    import graspkit
    from graspkit import render

    default = render.MAX_RENDER_WORKERS
    with tempfile.TemporaryDirectory() as tmp:
        result = graspkit.synthesize(a.mesh)
        times: dict[int, list[float]] = {1: [], default: []}
        for k in range(a.repeats):
            for workers in (1, default):
                render.MAX_RENDER_WORKERS = workers
                t0 = time.perf_counter()
                result.report(Path(tmp) / f"r{workers}-{k}", renderer=a.renderer)
                times[workers].append(time.perf_counter() - t0)
        render.MAX_RENDER_WORKERS = default
    one, many = statistics.median(times[1]), statistics.median(times[default])
    print(f"one child at a time: {one:.1f} s; side by side (at most {default}): {many:.1f} s; ratio {one / many:.2f}")


if __name__ == "__main__":
    main()
