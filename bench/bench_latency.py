"""What a user waits for: the wall time of whole `graspkit` commands (issue 16, target 1).

    GRASPKIT_SHARED=../shared python bench/bench_latency.py [--repeats 5] [--mesh stanford-bunny.obj]

Each command runs as its own process, as a user starts it, `--repeats` times interleaved, and the
median wall time is reported: `graspkit --help`, `graspkit plugins`, `graspkit run MESH` with a
cold cache (hierarchy and fingertip masks built), with the hierarchy cached but the fingertip
masks not, and fully cached; plus the split of the cached run from its JSON timings and whether it
imported Open3D. Baselines in the same run: the cold run against the cached one.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

GRASPKIT = [sys.executable, "-m", "graspkit"]


def wall(argv: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--mesh", default="stanford-bunny.obj")
    args = ap.parse_args()
    shared = os.environ.get("GRASPKIT_SHARED")
    if not shared:
        sys.exit("bench_latency: set GRASPKIT_SHARED to the shared folder (its meshes/ are used)")
    mesh = str(Path(shared) / "meshes" / args.mesh)
    scratch = Path(tempfile.mkdtemp(prefix="graspkit-latency-"))
    env = {**os.environ, "GRASPKIT_CACHE": str(scratch / "warm")}
    out = scratch / "r.json"
    run = [*GRASPKIT, "run", mesh, "-q", "--workers", "1"]
    subprocess.run([*run, "--json", str(out)], env=env, check=True)  # warm the cache
    times: dict[str, list[float]] = {k: [] for k in ("help", "plugins", "cold", "masks cold", "cached")}
    for i in range(args.repeats):
        times["help"].append(wall([*GRASPKIT, "--help"], env))
        times["plugins"].append(wall([*GRASPKIT, "plugins"], env))
        cold = {**env, "GRASPKIT_CACHE": str(scratch / f"cold{i}")}
        times["cold"].append(wall(run, cold))
        for tip in Path(cold["GRASPKIT_CACHE"]).glob("*-tip-*.npz"):
            tip.unlink()
        times["masks cold"].append(wall(run, cold))
        times["cached"].append(wall(run, env))
    subprocess.run([*run, "--json", str(out)], env=env, check=True)
    t = json.loads(out.read_text())["timings"]
    probe = "import sys, runpy; sys.argv = ['graspkit', *sys.argv[1:]]; "
    probe += "from graspkit.cli import main\ntry: main()\nexcept SystemExit: pass\nprint('open3d' in sys.modules)"
    imported = subprocess.run([sys.executable, "-c", probe, "run", mesh, "-q", "--workers", "1"], env=env,
                              capture_output=True, text=True).stdout.strip()  # fmt: skip
    print(f"{args.mesh}: median wall seconds over {args.repeats} interleaved repeats (one process per command)")
    for name, values in times.items():
        print(f"  {name:<11} {statistics.median(values):6.2f} s   (min {min(values):.2f}, max {max(values):.2f})")
    ratio = statistics.median(times["cold"]) / statistics.median(times["cached"])
    print(f"  cold / cached: {ratio:.2f}x")
    print(f"  cached run split: load {t['load_s']:.2f} s, fingertip {t['collision_s']:.2f} s "
          f"({t.get('collision_cache')}), search {t['search_s']:.2f} s; Open3D imported: {imported}")  # fmt: skip
    load = os.getloadavg()[0]
    print(f"  machine load average {load:.1f} on {os.cpu_count()} cores (figures scale with it)")
    shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
