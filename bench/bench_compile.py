"""What compiling graspkit's numba kernels costs a first run (issue 24, first run).

    python bench/bench_compile.py [--against DIR] [--mesh meshes/bean.off]

Every figure comes from a fresh interpreter with a fresh numba cache (NUMBA_CACHE_DIR in a new
temporary directory) and a fresh hierarchy cache (GRASPKIT_CACHE), as after an install:

- ``compile all``: numba's compile time, wall and CPU, while a default run on MESH and a
  4-contact run (the kernels a 3-contact default does not call) execute: every kernel graspkit has,
  for the signatures runs use, measured from numba's own ``numba:compile`` events (outermost ones);
- ``first run`` / ``its compiling``: that cold default run (``python -m graspkit run MESH``
  semantics through `graspkit.synthesize`), and the part of it numba spent compiling;
- ``warm``: ``graspkit.kernels.warm()`` in a fresh cache (code that has it);
- ``after warm`` / ``second``: the first default run in a new process after ``warm`` (its caches
  otherwise fresh), and the run after that (everything cached), as ``graspkit run`` processes.

With ``--against DIR`` the same figures for another checkout's code (PYTHONPATH=DIR, e.g. the
previous commit's): the cold runs of both codes run at the same time, so that both see the same
machine load, ``--repeats`` times (minimum shown). CPU
seconds are the process's own (user + system): on a busy machine wall time stretches, CPU time
much less. Takes a few minutes per code on a quiet 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: run in the child: the runs, numba's compile events timed by wall and CPU clocks
PROBE = r"""
import json, sys, time
from numba.core import event

spans = {"wall": 0.0, "cpu": 0.0}
depth = [0, 0.0, 0.0]


class Timer(event.Listener):
    def on_start(self, ev):
        if depth[0] == 0:
            depth[1], depth[2] = time.perf_counter(), time.process_time()
        depth[0] += 1

    def on_end(self, ev):
        depth[0] -= 1
        if depth[0] == 0:
            spans["wall"] += time.perf_counter() - depth[1]
            spans["cpu"] += time.process_time() - depth[2]


event.register("numba:compile", Timer())
t0, c0 = time.perf_counter(), time.process_time()
import graspkit

mesh, what = sys.argv[1], sys.argv[2]
if what == "warm":
    from graspkit import kernels

    kernels.warm()
else:
    graspkit.synthesize(mesh, seed=0)
    first = {"wall": time.perf_counter() - t0, "cpu": time.process_time() - c0, **{f"compile_{k}": v for k, v in spans.items()}}
    if what == "all":
        graspkit.synthesize(mesh, seed=0, contacts=4)
print("RESULT " + json.dumps({"wall": time.perf_counter() - t0, "cpu": time.process_time() - c0,
                              **{f"compile_{k}": v for k, v in spans.items()}, **({"first": first} if what != "warm" else {})}))
"""


def child(code: str, env: dict[str, str], *args: str) -> dict:
    """Run PROBE (or the `graspkit` program when args start with "run") with `code` first on the path."""
    env = {**env, "PYTHONPATH": code}
    if args[0] == "run":
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "graspkit", *args, "-q"], env=env, check=True, cwd=tempfile.gettempdir(),
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        return {"wall": wall, "cpu": after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime}
    res = subprocess.run([sys.executable, "-c", PROBE, *args], env=env, capture_output=True, text=True,
                         cwd=tempfile.gettempdir())  # fmt: skip
    if res.returncode != 0:
        raise SystemExit(f"bench_compile: {code}: {args}: {res.stderr.strip().splitlines()[-1:]}")
    line = [x for x in res.stdout.splitlines() if x.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT ") :])


def fresh() -> dict[str, str]:
    """The environment with a new, empty numba cache and hierarchy cache."""
    base = tempfile.mkdtemp(prefix="bench_compile_")
    return {**os.environ, "NUMBA_CACHE_DIR": f"{base}/numba", "GRASPKIT_CACHE": f"{base}/graspkit"}


def has_warm(code: str) -> bool:
    return (Path(code) / "graspkit" / "kernels.py").exists()


def cold(codes: dict[str, str], mesh: str, repeats: int) -> dict[str, dict[str, dict]]:
    """The cold rows of every code, all codes at once (so that they see the same machine load),
    `repeats` times; each figure is its minimum over the repeats."""
    out: dict[str, dict[str, dict]] = {label: {} for label in codes}
    for _ in range(repeats):
        with ThreadPoolExecutor(len(codes)) as pool:
            runs = dict(
                zip(codes, pool.map(lambda code: child(code, fresh(), mesh, "all"), codes.values()), strict=True)
            )
        for label, allk in runs.items():
            got = {"compile all": {"wall": allk["compile_wall"], "cpu": allk["compile_cpu"]},
                   "first run": {"wall": allk["first"]["wall"], "cpu": allk["first"]["cpu"]},
                   "its compiling": {"wall": allk["first"]["compile_wall"], "cpu": allk["first"]["compile_cpu"]}}  # fmt: skip
            for name, row in got.items():
                old = out[label].get(name)
                out[label][name] = row if old is None else {k: min(v, old[k]) for k, v in row.items()}
    return out


def measure(code: str, mesh: str) -> dict[str, dict]:
    """The rows after `warm`, for code that has it."""
    rows: dict[str, dict] = {}
    if has_warm(code):
        env = fresh()
        warm = child(code, env, mesh, "warm")
        rows["warm"] = {"wall": warm["wall"], "cpu": warm["cpu"]}
        rows["after warm"] = child(code, env, "run", mesh)
        rows["second"] = child(code, env, "run", mesh)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", help="another checkout whose code is measured the same way")
    parser.add_argument("--mesh", default=str(ROOT / "meshes" / "bean.off"))
    parser.add_argument("--repeats", type=int, default=2, help="cold runs of each code (the minimum is shown)")
    args = parser.parse_args()
    codes = {"this": str(ROOT)} | ({"against": str(Path(args.against).resolve())} if args.against else {})
    results = cold(codes, args.mesh, args.repeats)
    for label, code in codes.items():
        results[label].update(measure(code, args.mesh))
    names = ["compile all", "first run", "its compiling", "warm", "after warm", "second"]
    head = f"{'row':<16}" + "".join(f"{label + ' wall':>14}{label + ' cpu':>13}" for label in results)
    print(head)
    for name in names:
        cells = ""
        for label in results:
            row = results[label].get(name)
            cells += f"{row['wall']:>13.2f}s{row['cpu']:>12.2f}s" if row else f"{'-':>14}{'-':>13}"
        print(f"{name:<16}{cells}")
    if "against" in results:
        a, b = results["this"]["compile all"], results["against"]["compile all"]
        print(f"compile all, this / against: wall {a['wall'] / b['wall']:.2f}x, cpu {a['cpu'] / b['cpu']:.2f}x")
    this = results["this"]
    if "after warm" in this:
        print(f"after warm / second run: wall {this['after warm']['wall'] / this['second']['wall']:.2f}x, "
              f"cpu {this['after warm']['cpu'] / this['second']['cpu']:.2f}x")  # fmt: skip
    print(json.dumps(results))


if __name__ == "__main__":
    main()
