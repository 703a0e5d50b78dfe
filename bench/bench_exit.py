"""What the `graspkit` program's quick exit saves (`graspkit.cli.app.run_program`).

    python bench/bench_exit.py [--repeats 5] [--mesh meshes/bean.off]

The same cached default run, as two kinds of process, interleaved: the program
(``python -m graspkit run MESH``, which ends through `run_program`: exit handlers, flush,
``os._exit``) and `graspkit.cli.main` called from Python (``python -c``), which ends as any
Python program does, tearing the interpreter down (numba, llvmlite, SciPy, fcl, ... finalised).
Both do the same work before that; the difference is the teardown. Wall and CPU (user + system)
seconds, min and median; numba's and the hierarchy's caches are filled by a first run of each.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FROM_PYTHON = "import sys; sys.argv = ['graspkit', *sys.argv[1:]]; from graspkit.cli import main; main()"


def timed(argv: list[str]) -> tuple[float, float]:
    """Wall and CPU seconds of one process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tempfile.gettempdir())
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--mesh", default=str(ROOT / "meshes" / "bean.off"))
    args = parser.parse_args()
    out = Path(tempfile.mkdtemp(prefix="bench_exit_")) / "r.json"
    run = ["run", args.mesh, "-q", "--json", str(out)]
    kinds = {"program (quick exit)": [sys.executable, "-m", "graspkit", *run],
             "main() from Python (teardown)": [sys.executable, "-c", FROM_PYTHON, *run]}  # fmt: skip
    for argv in kinds.values():
        timed(argv)  # caches filled
    seen: dict[str, list[tuple[float, float]]] = {k: [] for k in kinds}
    for _ in range(args.repeats):
        for kind, argv in kinds.items():
            seen[kind].append(timed(argv))
    print(f"{'process':<32}{'wall min':>10}{'median':>9}{'cpu min':>10}{'median':>9}")
    for kind, rows in seen.items():
        walls, cpus = [r[0] for r in rows], [r[1] for r in rows]
        print(f"{kind:<32}{min(walls):>9.2f}s{statistics.median(walls):>8.2f}s"
              f"{min(cpus):>9.2f}s{statistics.median(cpus):>8.2f}s")  # fmt: skip
    quick, slow = (statistics.median(r[1] for r in seen[k]) for k in kinds)
    print(f"teardown saved: {slow - quick:.2f} s CPU per run (median), {1 - quick / slow:.0%} of the run's CPU time")


if __name__ == "__main__":
    main()
