"""The study's CSV store: one row per result, appended per finished task, read back whole."""

from __future__ import annotations

import csv
import io
import math
import os
import sys
import time
from typing import Any

import numpy as np

from graspkit.errors import GraspkitError

COLUMNS = [
    "experiment", "mesh", "setting", "run", "task_rows", "method", "seed", "start", "levels", "top_faces",
    "faces_top", "faces_level0", "neighborhood", "reach", "contacts", "quality", "reachability", "objective",
    "force_closed", "reachable", "evaluations", "steps", "seconds", "draws", "faces", "level", "n_faces",
    "nb_min", "nb_q1", "nb_median", "nb_q3", "nb_max", "nb_mean", "candidates",
]  # fmt: skip


def read_rows(path: str, name: str) -> list[dict[str, str]]:
    """The complete tasks' rows of an experiment CSV (an interrupted task's partial rows dropped)."""
    if not os.path.exists(path):
        return []
    with open(path, newline="") as fh:
        text = fh.read()
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None:
        return []
    if header != COLUMNS[: len(header)]:  # an older graspkit's CSV lacks only the newest columns
        raise GraspkitError(path, "not a graspkit experiment CSV (unexpected columns); use another --out")
    complete_text = text if text.endswith("\n") else text[: text.rfind("\n") + 1]  # drop a cut-off last line
    rows = [r for r in csv.DictReader(io.StringIO(complete_text)) if None not in r.values() and None not in r]
    groups: dict[tuple[str, str, str], list[dict[str, str]]] = {}
    for r in rows:
        if r["experiment"] != name:
            raise GraspkitError(path, f"holds rows of experiment {r['experiment']!r}, not {name!r}")
        groups.setdefault((r["mesh"], r["setting"], r["run"]), []).append(r)
    return [r for g in groups.values() if all(len(g) == int(x["task_rows"] or -1) for x in g) for r in g]


class Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, name: str, total: int, done: int, enabled: bool = True) -> None:
        self.name, self.total, self.done, self.enabled = name, total, done, enabled
        self.t0, self.start_done = time.perf_counter(), done
        self.show()

    def show(self, extra: str = "") -> None:
        if not self.enabled:
            return
        width = 30
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(width * frac) + "." * (width - int(width * frac))
        ran = self.done - self.start_done
        eta = (time.perf_counter() - self.t0) / ran * (self.total - self.done) if ran else float("nan")
        eta_s = f" eta {eta:.0f}s" if math.isfinite(eta) else ""
        sys.stderr.write(f"\r{self.name} [{bar}] {self.done}/{self.total}{eta_s} {extra[:40]:<40}")
        sys.stderr.flush()

    def step(self, extra: str = "") -> None:
        self.done += 1
        self.show(extra)

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def _write_rows(fh: Any, rows: list[dict[str, Any]], header: bool = False) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, COLUMNS, lineterminator="\n")
    if header:
        w.writeheader()
    for r in rows:
        w.writerow({c: r.get(c, "") for c in COLUMNS})
    fh.write(buf.getvalue())  # one write per task: a kill leaves at most one cut-off line


def _num(rows: list[dict[str, str]], col: str) -> np.ndarray:
    return np.array([float(r[col]) for r in rows if r.get(col, "") != ""], dtype=np.float64)


def _stats(x: np.ndarray) -> dict[str, float | int]:
    if not len(x):
        return {"n": 0}
    q = np.percentile(x, [25, 50, 75])
    return {"n": int(len(x)), "mean": float(x.mean()), "min": float(x.min()), "q1": float(q[0]),
            "median": float(q[1]), "q3": float(q[2]), "max": float(x.max())}  # fmt: skip


def _group(rows: list[dict[str, str]], *cols: str) -> dict[tuple[str, ...], list[dict[str, str]]]:
    out: dict[tuple[str, ...], list[dict[str, str]]] = {}
    for r in rows:
        out.setdefault(tuple(r[c] for c in cols), []).append(r)
    return out


def steps_table(rows: list[dict[str, str]]) -> dict[str, dict[str, dict[str, float]]]:
    """Fig. 6: per number of coarsening steps u, max and mean hill-climbing steps on each level."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for r in rows:
        steps = [int(s) for s in r["steps"].split(";")] if r["steps"] else []
        u = int(r["levels"])
        for i, s in enumerate(steps):  # listed from the top level (u) down to level 0
            cell = out.setdefault(str(u), {}).setdefault(str(u - i), {"max": 0, "sum": 0, "n": 0})
            cell["max"] = max(cell["max"], s)
            cell["sum"] += s
            cell["n"] += 1
    for per in out.values():
        for cell in per.values():
            cell["mean"] = cell.pop("sum") / cell.pop("n")
    return out
