"""Print the Markdown tables of docs/results.md's "graspkit's default run" section.

    python scripts/outcome_tables.py [docs/images/results]

Reads feasibility.json, best-known.csv and anytime.csv written by `graspkit experiment
feasibility|best-known|anytime` (see scripts/reproduce.sh, ONLY=default) and prints the
feasibility table (paper vs default objective), the best-known table and the anytime medians.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np

from graspkit.study.anytime import anytime_curves
from graspkit.study.best_known import best_known_table


def feasibility(folder: Path) -> None:
    path = folder / "feasibility.json"
    if not path.exists():
        return
    doc = json.loads(path.read_text())
    shares = doc["feasible_share"]
    runs = {f"{g['mesh']}/{g['setting']}": g["runs"] for g in doc["groups"]}
    meshes = list(dict.fromkeys(k.split("/")[0] for k in shares))
    cols = ["r=0.5/paper", "r=0.5/feasible", "r=0.33/paper", "r=0.33/feasible"]
    print("| mesh | seeds | r = 0.5, paper | r = 0.5, default | r = 0.33, paper | r = 0.33, default |")
    print("| --- | --- | --- | --- | --- | --- |")
    for m in meshes:
        cells = [f"{100 * shares[f'{m}/{c}']:.0f}%" if f"{m}/{c}" in shares else "" for c in cols]
        print(f"| {m} | {runs.get(f'{m}/{cols[1]}', '')} | " + " | ".join(cells) + " |")
    print()


def best_known(folder: Path) -> None:
    path = folder / "best-known.csv"
    if not path.exists():
        return
    with open(path, newline="") as fh:
        table = best_known_table(list(csv.DictReader(fh)))
    # default-before: the best default run of earlier versions, kept so that the best known never falls
    methods = ["sample", "restarts", "restarts8-ring3", "default-before", "default"]
    print(
        "| mesh | r | best of 3 x 50k samples | best of 64 restarts | best of 8, ring 3 | best earlier default run "
        "| best default run | best known | median default run | median / best known | best of one 50k batch (median) "
        "| median run beats it |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for t in table:
        cells = [f"{t['best'].get(m, float('nan')):.4f}" for m in methods]
        print(
            f"| {t['mesh']} | {t['setting'][2:]} | " + " | ".join(cells) + f" | {t['best_known']:.4f} | "
            f"{t['default_median']:.4f} | {t['ratio']:.2f} | {t['sample_batch_median']:.4f} | "
            f"{'yes' if t['beats_sampling'] else 'no'} |"
        )
    print()


def anytime(folder: Path) -> None:
    path = folder / "anytime.csv"
    if not path.exists():
        return
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    budgets = np.array([0.5, 1.0, 2.0, 4.0, 8.0])
    curves = anytime_curves(rows, budgets)
    print("| mesh | r | method | " + " | ".join(f"{b:g} s" for b in budgets) + " |")
    print("| --- | --- | --- | " + " | ".join("---" for _ in budgets) + " |")
    for (mesh, setting, method), c in sorted(curves.items()):
        med = np.median(c, axis=0)
        print(
            f"| {mesh} | {setting[2:]} | {method} (median of {len(c)}) | " + " | ".join(f"{x:.4f}" for x in med) + " |"
        )
    print()


def main() -> None:
    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/images/results")
    feasibility(folder)
    best_known(folder)
    anytime(folder)


if __name__ == "__main__":
    main()
