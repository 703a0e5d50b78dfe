"""Results into pandas: one row per run of every result file in a directory, for your own analysis.

A `graspkit.result/1` file holds every run (best first) with its seed, grasp and per-level record.
This makes a few results (restarts on two shipped meshes) and reads all of them back with
`graspkit.Result.from_json`, into a DataFrame of runs and one of levels.

    python examples/read_results.py [OUT_DIR]       # writes OUT_DIR/results/*.json, OUT_DIR/runs.csv
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

import graspkit

MESHES = Path(__file__).resolve().parent.parent / "meshes"


def runs_frame(directory: Path) -> pd.DataFrame:
    """One row per run of every ``*.json`` result in `directory`."""
    rows = []
    for path in sorted(directory.glob("*.json")):
        result = graspkit.Result.from_json(path)
        for rank, run in enumerate(result.runs):
            g = run.grasp
            rows.append({"file": path.name, "rank": rank, "seed": run.seed, "Q": g.quality,
                         "R": g.reachability, "force_closed": g.force_closed, "reachable": g.reachable,
                         "evaluations": run.evaluations, "strands": run.strands,
                         "faces": tuple(int(f) for f in g.faces)})  # fmt: skip
    return pd.DataFrame(rows)


def levels_frame(directory: Path) -> pd.DataFrame:
    """One row per (result, run, level): the per-level record of the search."""
    rows = []
    for path in sorted(directory.glob("*.json")):
        for run in graspkit.Result.from_json(path).runs:
            for level in run.levels:
                rows.append({"file": path.name, "seed": run.seed, "level": level["level"],
                             "faces": level["faces"], "steps": level["steps"],
                             "evaluations": level["evaluations"], "objective": level["objective"]})  # fmt: skip
    return pd.DataFrame(rows)


def main(out: Path) -> None:
    results = out / "results"
    results.mkdir(parents=True, exist_ok=True)
    for name in ("bean.off", "box.off"):
        graspkit.synthesize(MESHES / name, restarts=3, fingertip=False).to_json(results / f"{Path(name).stem}.json")
    runs = runs_frame(results)
    print(runs.groupby("file")[["Q", "evaluations"]].describe().round(4).T)
    print(levels_frame(results).groupby("level")[["faces", "steps", "evaluations"]].median())
    runs.to_csv(out / "runs.csv", index=False)
    print(f"wrote {out / 'runs.csv'}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("examples-out"))
