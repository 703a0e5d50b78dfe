"""Certified bounds on the shared meshes (issue 26): best grasp, proven bound and gap per cell.

    GRASPKIT_SHARED=/path/to/shared python bench/bench_certify.py --out cert.json \\
        [--meshes teapot.off bunny.off | path/to/mesh.off] [--reach 0.133 0.33 0.5] [--time-budget 60] [--no-collision]
        [--clock cpu] [--jobs 2]
    python bench/bench_certify.py --markdown cert.json

Per (mesh, r) cell, `graspkit.certify` with default options otherwise (one seed run, then the
branch and bound for `--time-budget` seconds of wall time, or with `--clock cpu` of the process's CPU
time, gap target 1%); `--jobs N` runs N cells at a time, each in a process of its own (use it with
`--clock cpu`: with wall time, cells sharing the machine get less done). Printed: faces, the seed run's Q,
the best Q met, the proven upper bound, the gap, nodes bounded, exact leaves and seconds of branch
and bound. A name in `--meshes` that is an existing file is read from there, any other from
$GRASPKIT_SHARED/meshes. The same rows go to `--out` (JSON, or CSV if the name ends in .csv);
`--markdown FILE` renders an `--out` JSON file of earlier runs as docs/results.md's table.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import time
from pathlib import Path

ALL = ["teapot.off", "bunny.off", "cow.off", "dinopet.off", "genustwo.off", "holyplate.off", "octopus.off",
       "torus30x30.off", "stanford-bunny.obj"]  # fmt: skip


def cell(path: Path, reach: float, budget: float, gap: float, collision: bool, clock: str = "wall") -> dict:
    """One certify run and its row."""
    import graspkit

    t0 = time.perf_counter()
    res = graspkit.certify(str(path), reach=reach, fingertip=collision, gap=gap, time_budget=budget,
                           clock=time.process_time if clock == "cpu" else None)  # fmt: skip
    c = res.doc["certificate"]
    return {
        "mesh": path.name, "faces": res.doc["mesh"]["faces_per_level"][0], "reach": reach,
        "seed_q": c["seed_best"], "best": c["best"],
        "bound": c["upper_bound"], "gap": c["gap"], "proven": c["proven_optimal"], "stopped": c["stopped"],
        "nodes": c["nodes"], "open": c["open_nodes"], "leaves": c["leaves"], "bnb_s": c["seconds"],
        "wall_s": time.perf_counter() - t0, "clock": clock,
    }  # fmt: skip


def markdown(rows: list[dict]) -> str:
    """docs/results.md's certified-bound table: one row per (mesh, r)."""

    def f(x: float | None) -> str:
        return "none" if x is None else f"{x:.4f}"

    out = ["| mesh | faces | r | default run Q | best met | proven bound | gap | default run / bound | nodes | s |",
           "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        ratio = "-" if r["seed_q"] is None or not r["bound"] else f"{r['seed_q'] / r['bound']:.2f}"
        gap = f"**{100 * r['gap']:.2f}%** (proven)" if r["proven"] else f"{100 * r['gap']:.1f}%"
        if r["stopped"] == "exhausted":
            gap = "**0** (exhausted)"
        bound = "none: no grasp can count" if r["bound"] is None else f(r["bound"])
        out.append(f"| {Path(r['mesh']).stem} | {r['faces']:,} | {r['reach']} | {f(r['seed_q'])} | {f(r['best'])} | "
                   f"{bound} | {gap} | {ratio} | {r['nodes']:,} | {r['bnb_s']:.0f} |")  # fmt: skip
    return "\n".join(out)


def show(row: dict) -> None:
    """One finished cell as a line of the printed table."""

    def f(x: float | None) -> str:
        return "    none" if x is None else f"{x:8.4f}"

    print(f"{row['mesh']:20s} {row['faces']:6d} {row['reach']:6.3f} {f(row['seed_q'])} {f(row['best'])} {f(row['bound'])} "
          f"{100 * row['gap']:6.2f}% {row['nodes']:9d} {row['leaves']:7d} {row['bnb_s']:6.1f}  "
          f"{row['stopped']}", flush=True)  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", nargs="+", default=ALL)
    ap.add_argument("--reach", nargs="+", type=float, default=[0.133, 0.33, 0.5])
    ap.add_argument("--time-budget", type=float, default=60.0, help="seconds of branch and bound per cell")
    ap.add_argument("--gap", type=float, default=0.01)
    ap.add_argument("--clock", choices=["wall", "cpu"], default="wall",
                    help="what --time-budget and the seconds count: wall time, or this process's CPU time (on a busy "
                         "machine, other jobs then do not shorten the budget)")  # fmt: skip
    ap.add_argument("--no-collision", action="store_true")
    ap.add_argument("--jobs", type=int, default=1, help="cells run at a time, each in a process of its own")
    ap.add_argument("--out", help="JSON (or .csv) file for the rows")
    ap.add_argument("--markdown", metavar="JSON", help="print an --out JSON file's rows as results.md's table")
    a = ap.parse_args()
    if a.markdown:
        print(markdown(json.loads(Path(a.markdown).read_text())))
        return
    if not a.out:
        ap.error("--out is required (or --markdown JSON)")
    shared = os.environ.get("GRASPKIT_SHARED")
    if not shared and not all(Path(name).is_file() for name in a.meshes):
        sys.exit("bench_certify: set GRASPKIT_SHARED to the directory holding meshes/")
    if a.jobs < 1:
        ap.error("--jobs must be at least 1")
    cells = [(Path(name) if Path(name).is_file() else Path(str(shared)) / "meshes" / name, reach)
             for name in a.meshes for reach in a.reach]  # fmt: skip
    print(f"{'mesh':20s} {'faces':>6s} {'r':>6s} {'seed Q':>8s} {'best':>8s} {'bound':>8s} {'gap':>7s} "
          f"{'nodes':>9s} {'leaves':>7s} {'s':>6s}  stopped")  # fmt: skip
    args = [(path, reach, a.time_budget, a.gap, not a.no_collision, a.clock) for path, reach in cells]
    if a.jobs == 1:
        rows = []
        for arg in args:
            rows.append(cell(*arg))
            show(rows[-1])
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(a.jobs, mp_context=mp.get_context("spawn")) as pool:
            futures = {pool.submit(cell, *arg): i for i, arg in enumerate(args)}
            done: dict[int, dict] = {}
            for fut in as_completed(futures):
                done[futures[fut]] = fut.result()
                show(done[futures[fut]])
        rows = [done[i] for i in range(len(args))]  # the cells' order, whatever order they ended in
    out = Path(a.out)
    if out.suffix == ".csv":
        with out.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    else:
        out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
