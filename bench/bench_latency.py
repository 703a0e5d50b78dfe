"""What a user waits for: the wall time of whole `graspkit` commands (issue 16, target 1).

    GRASPKIT_SHARED=../shared python bench/bench_latency.py [--repeats 5] [--mesh stanford-bunny.obj]
        [--against ../main]

Each command runs as its own process, as a user starts it, `--repeats` times interleaved, and the
min and median wall times are reported: `graspkit --help`, `graspkit plugins`, `graspkit run MESH`
with default options and a cold cache (hierarchy and fingertip masks built), with the hierarchy
cached but the fingertip masks not, and fully cached; plus the floor every command pays (Python
and NumPy starting) and the split of the cached run from its JSON timings and which heavy
modules (`HEAVY`: Open3D, numba, SciPy's packages, pydantic, ...) it imported. Baselines in the same run: the cold run against the cached one, and with
`--against DIR` every command also run from another checkout's code (PYTHONPATH=DIR),
interleaved with this one's, so that both see the same machine load.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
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
#: modules whose import is a visible part of a command's start-up (reported for the cached run)
HEAVY = ("open3d", "numba", "scipy.spatial", "scipy.sparse", "scipy.linalg", "scipy.special", "scipy.optimize",
         "scipy._lib._util", "pydantic", "fcl")  # fmt: skip


#: where the commands run: not a checkout, whose graspkit `python -m` would import first
NEUTRAL = tempfile.gettempdir()


#: CPU seconds (user + system) of every command timed, by code and row: less sensitive than wall
#: time to other jobs on the machine (a busy core stretches wall time, not the work done)
CPU: dict[str, dict[str, list[float]]] = {}


def wall(argv: list[str], env: dict[str, str], label: str = "", row: str = "") -> float:
    """Wall seconds of one command; its CPU seconds go to CPU[label][row]."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=NEUTRAL)
    took = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    CPU.setdefault(label, {}).setdefault(row, []).append(cpu)
    return took


def code_env(base: dict[str, str], code: str) -> dict[str, str]:
    """`base` with `code`'s graspkit first on the path."""
    rest = [p for p in base.get("PYTHONPATH", "").split(os.pathsep) if p and p not in (ROOT, code)]
    return {**base, "PYTHONPATH": os.pathsep.join([code, *rest])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--mesh", default="stanford-bunny.obj")
    ap.add_argument("--against", help="another checkout whose graspkit is timed interleaved with this one")
    ap.add_argument("--rows", default=",".join(ROWS), help=f"rows to time, comma-separated (default: {','.join(ROWS)})")
    args = ap.parse_args()
    rows = [r for r in ROWS if r in args.rows.split(",")]
    shared = os.environ.get("GRASPKIT_SHARED")
    if not shared:
        sys.exit("bench_latency: set GRASPKIT_SHARED to the shared folder (its meshes/ are used)")
    mesh = str(Path(shared) / "meshes" / args.mesh)
    start_load = os.getloadavg()[0]
    scratch = Path(tempfile.mkdtemp(prefix="graspkit-latency-"))
    codes = {"this": ROOT} | ({"against": str(Path(args.against).resolve())} if args.against else {})
    run = [*GRASPKIT, "run", mesh, "-q"]  # default options (fingertip model on, the default beam run)
    envs = {}
    for label, code in codes.items():
        envs[label] = code_env({**os.environ, "GRASPKIT_CACHE": str(scratch / label / "warm")}, code)
        subprocess.run(run, env=envs[label], check=True, stdout=subprocess.DEVNULL, cwd=NEUTRAL)  # warm the cache
    times = {label: {k: [] for k in rows} for label in codes}
    for i in range(args.repeats):
        for label, env in envs.items():
            t = times[label]
            cold = {**env, "GRASPKIT_CACHE": str(scratch / label / f"cold{i}")}
            commands = {
                "python+numpy": ([sys.executable, "-c", "import numpy"], env),
                "help": ([*GRASPKIT, "--help"], env),
                "plugins": ([*GRASPKIT, "plugins"], env),
                "cold": (run, cold),
                "masks cold": (run, cold),
                "cached": (run, env),
            }
            for row in rows:
                if row == "masks cold":
                    if "cold" not in rows:  # the hierarchy first, then its masks are dropped
                        wall(run, cold)
                    for tip in Path(cold["GRASPKIT_CACHE"]).glob("*-tip-*.npz"):
                        tip.unlink()
                t[row].append(wall(*commands[row], label, row))
    for what, table in (("wall", times), ("CPU (user + system)", CPU)):
        print(f"{args.mesh}: {what} seconds over {args.repeats} interleaved repeats (one process per command)")
        print(f"  {'command':<13}" + "".join(f"{label + ': median (min-max)':>28}" for label in codes))
        for name in rows:
            cells = []
            for label in codes:
                v = table[label][name]
                cells.append(f"{statistics.median(v):6.2f} ({min(v):.2f}-{max(v):.2f})")
            print(f"  {name:<13}" + "".join(f"{c:>28}" for c in cells))
    for label, env in envs.items():
        t = times[label]
        ratio = statistics.median(t["cold"]) / statistics.median(t["cached"]) if "cold" in t and "cached" in t else None
        out = scratch / f"{label}.json"
        subprocess.run([*run, "--json", str(out)], env=env, check=True, cwd=NEUTRAL)
        split = json.loads(out.read_text())["timings"]
        probe = "import sys; sys.argv = ['graspkit', *sys.argv[1:]]; "
        probe += "from graspkit.cli import main\ntry: main()\nexcept SystemExit: pass\n"
        probe += f"print(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
        loaded = subprocess.run([sys.executable, "-c", probe, "run", mesh, "-q"], env=env, cwd=NEUTRAL,
                                capture_output=True, text=True).stdout.split()  # fmt: skip
        imported = "open3d" in loaded
        where = subprocess.run([sys.executable, "-c", "import graspkit; print(graspkit.__file__)"], env=env,
                               cwd=NEUTRAL, capture_output=True, text=True).stdout.strip()  # fmt: skip
        cold_ratio = f"cold / cached {ratio:.2f}x; " if ratio is not None else ""
        print(f"  {label} ({where}): {cold_ratio}cached run split: load {split['load_s']:.2f} s, fingertip "
              f"{split['collision_s']:.2f} s ({split.get('collision_cache')}), search {split['search_s']:.2f} s; "
              f"Open3D imported: {imported}")  # fmt: skip
        print(f"    heavy modules the cached run imports: {', '.join(loaded) or 'none'} "
              f"(of {', '.join(HEAVY)})")  # fmt: skip
    load = os.getloadavg()[0]
    print(f"  machine load average {start_load:.1f} at the start, {load:.1f} at the end, on {os.cpu_count()} cores "
          "(wall figures scale with it)")  # fmt: skip
    shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
