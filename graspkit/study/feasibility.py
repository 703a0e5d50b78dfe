"""graspkit's default run (beyond Sec. V): the share of runs that keep their promise, force-closed
and reachable, under the paper's objective and graspkit's ("feasible"), fingertip model on."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from graspkit.study.base import Config, Experiment, Setting, Task, default_problem, default_run, outcome_row
from graspkit.study.store import _group


class Feasibility(Experiment):
    name = "feasibility"
    reproduces = "graspkit's default run: feasibility (docs/results.md)"

    def settings(self, cfg: Config) -> list[Setting]:
        return [(f"r={r}/{objective}", "feasibility", {"reach": r, "objective": objective, "levels": cfg.steps})
                for r in (0.5, 0.33) for objective in ("paper", "feasible")]  # fmt: skip

    def execute(self, task: Task) -> list[dict[str, Any]]:
        p = task.params
        reach, seed = float(p["reach"]), int(p["seed"]) + task.run
        problem = default_problem(task.mesh, reach, p["objective"], True, 0, int(p["levels"]), int(p["top_faces"]))
        t0 = time.perf_counter()
        run = default_run(problem, seed)
        return [outcome_row(p["objective"], run, reach, time.perf_counter() - t0, seed)]

    def summarize(self, rows: list[dict[str, str]], summary: dict[str, Any]) -> None:
        summary["feasible_share"] = {
            f"{m}/{s}": float(np.mean([r["force_closed"] == "1" and r["reachable"] == "1" for r in g]))
            for (m, s), g in _group(rows, "mesh", "setting").items()
        }
