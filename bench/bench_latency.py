"""What a user waits for: the wall time of whole `graspkit` commands (issue 16, target 1).

    GRASPKIT_SHARED=../shared python bench/bench_latency.py [--repeats 5] [--mesh stanford-bunny.obj]
        [--against ../main]

Each command runs as its own process, as a user starts it, `--repeats` times interleaved, and the
min and median wall times are reported: `graspkit --help`, `graspkit plugins`, `graspkit run MESH`
with default options and a cold cache (hierarchy and fingertip masks built), with the hierarchy
cached but the fingertip masks not, and fully cached; plus the floor every command pays (Python
and NumPy starting) and the split of the cached run from its JSON timings and whether it
imported Open3D. Baselines in the same run: the cold run against the cached one, and with
`--against DIR` every command also run from another checkout's code (PYTHONPATH=DIR),
interleaved with this one's, so that both see the same machine load.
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
ROOT = str(Path(__file__).resolve().parent.parent)
ROWS = ("python+numpy", "help", "plugins", "cold", "masks cold", "cached")


#: where the commands run: not a checkout, whose graspkit `python -m` would import first
NEUTRAL = tempfile.gettempdir()


def wall(argv: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=NEUTRAL)
    return time.perf_counter() - t0


def code_env(base: dict[str, str], code: str) -> dict[str, str]:
    """`base` with `code`'s graspkit first on the path."""
    rest = [p for p in base.get("PYTHONPATH", "").split(os.pathsep) if p and p not in (ROOT, code)]
    return {**base, "PYTHONPATH": os.pathsep.join([code, *rest])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--mesh", default="stanford-bunny.obj")
    ap.add_argument("--against", help="another checkout whose graspkit is timed interleaved with this one")
    args = ap.parse_args()
    shared = os.environ.get("GRASPKIT_SHARED")
    if not shared:
        sys.exit("bench_latency: set GRASPKIT_SHARED to the shared folder (its meshes/ are used)")
    mesh = str(Path(shared) / "meshes" / args.mesh)
    scratch = Path(tempfile.mkdtemp(prefix="graspkit-latency-"))
    codes = {"this": ROOT} | ({"against": str(Path(args.against).resolve())} if args.against else {})
    run = [*GRASPKIT, "run", mesh, "-q"]  # default options (fingertip model on, the default beam run)
    envs = {}
    for label, code in codes.items():
        envs[label] = code_env({**os.environ, "GRASPKIT_CACHE": str(scratch / label / "warm")}, code)
        subprocess.run(run, env=envs[label], check=True, stdout=subprocess.DEVNULL, cwd=NEUTRAL)  # warm the cache
    times = {label: {k: [] for k in ROWS} for label in codes}
    for i in range(args.repeats):
        for label, env in envs.items():
            t = times[label]
            t["python+numpy"].append(wall([sys.executable, "-c", "import numpy"], env))
            t["help"].append(wall([*GRASPKIT, "--help"], env))
            t["plugins"].append(wall([*GRASPKIT, "plugins"], env))
            cold = {**env, "GRASPKIT_CACHE": str(scratch / label / f"cold{i}")}
            t["cold"].append(wall(run, cold))
            for tip in Path(cold["GRASPKIT_CACHE"]).glob("*-tip-*.npz"):
                tip.unlink()
            t["masks cold"].append(wall(run, cold))
            t["cached"].append(wall(run, env))
    print(f"{args.mesh}: wall seconds over {args.repeats} interleaved repeats (one process per command)")
    print(f"  {'command':<13}" + "".join(f"{label + ': median (min-max)':>28}" for label in codes))
    for name in ROWS:
        cells = []
        for label in codes:
            v = times[label][name]
            cells.append(f"{statistics.median(v):6.2f} ({min(v):.2f}-{max(v):.2f})")
        print(f"  {name:<13}" + "".join(f"{c:>28}" for c in cells))
    for label, env in envs.items():
        t = times[label]
        ratio = statistics.median(t["cold"]) / statistics.median(t["cached"])
        out = scratch / f"{label}.json"
        subprocess.run([*run, "--json", str(out)], env=env, check=True, cwd=NEUTRAL)
        split = json.loads(out.read_text())["timings"]
        probe = "import sys; sys.argv = ['graspkit', *sys.argv[1:]]; "
        probe += "from graspkit.cli import main\ntry: main()\nexcept SystemExit: pass\nprint('open3d' in sys.modules)"
        imported = subprocess.run([sys.executable, "-c", probe, "run", mesh, "-q"], env=env, cwd=NEUTRAL,
                                  capture_output=True, text=True).stdout.strip()  # fmt: skip
        where = subprocess.run([sys.executable, "-c", "import graspkit; print(graspkit.__file__)"], env=env,
                               cwd=NEUTRAL, capture_output=True, text=True).stdout.strip()  # fmt: skip
        print(f"  {label} ({where}): cold / cached {ratio:.2f}x; cached run split: load {split['load_s']:.2f} s, fingertip "
              f"{split['collision_s']:.2f} s ({split.get('collision_cache')}), search {split['search_s']:.2f} s; "
              f"Open3D imported: {imported}")  # fmt: skip
    load = os.getloadavg()[0]
    print(f"  machine load average {load:.1f} on {os.cpu_count()} cores (figures scale with it)")
    shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
