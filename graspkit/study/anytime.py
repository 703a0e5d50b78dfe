"""graspkit's default run (beyond Sec. V): the best feasible Q against wall time, per mesh and seed,
for graspkit (the runs of `graspkit run --time-budget`: a quick first run from a sampled chunk, then
default runs) and for random sampling (chunks of reachable grasps, each chunk's best found
exactly), both from the same prepared problem, for `BUDGET` seconds."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from graspkit.settings import DEFAULTS
from graspkit.study.base import Config, Experiment, Save, Setting, Task, default_problem

#: seconds of each anytime trajectory
BUDGET = 8.0
#: reachable grasps per sampling chunk
CHUNK = 2000


class Anytime(Experiment):
    name = "anytime"
    reproduces = "graspkit's default run: anytime (docs/results.md)"

    def settings(self, cfg: Config) -> list[Setting]:
        return [(f"r={r}", "anytime", {"reach": r, "samples": CHUNK, "levels": cfg.steps}) for r in (0.5, 0.133)]

    def execute(self, task: Task) -> list[dict[str, Any]]:
        from graspkit import multilevel, restarts
        from graspkit.study.baselines import best_exact, draw_reachable

        p = task.params
        reach, seed = float(p["reach"]), int(p["seed"]) + task.run
        problem = default_problem(task.mesh, reach, levels=int(p["levels"]), top_faces=int(p["top_faces"]))
        rows: list[dict[str, Any]] = []
        best = [0.0]

        def record(r: Any) -> None:
            if r.feasible:
                best[0] = max(best[0], r.quality)
            rows.append({"method": "graspkit", "seed": seed, "reach": reach, "quality": best[0],
                         "seconds": time.perf_counter() - t0, "evaluations": len(rows) + 1})  # fmt: skip

        def tasks(i: int) -> list[tuple[Any, int]]:
            return [
                (start, seed * 1000 + i) for start in multilevel.starts_for(problem, DEFAULTS.contacts, seed * 1000 + i)
            ]

        t0 = time.perf_counter()  # as `graspkit run --time-budget`: the same runner, on a warmed problem
        restarts.run_budget(problem, tasks, BUDGET, 1, record, time.perf_counter)
        level0 = problem.hierarchy.levels[0]
        allowed = None if problem.allowed is None else problem.allowed[0]
        evaluator = problem.objective(0).quality
        rng = np.random.default_rng(seed)
        t0, top, drawn = time.perf_counter(), 0.0, 0
        while time.perf_counter() - t0 < BUDGET:
            chunk, _ = draw_reachable(level0, 3, reach, int(p["samples"]), rng, allowed=allowed)
            _, q, _ = best_exact(evaluator, chunk)
            drawn += len(chunk)
            top = max(top, q)
            rows.append({"method": "sampling", "seed": seed, "reach": reach, "quality": top,
                         "seconds": time.perf_counter() - t0, "evaluations": drawn})  # fmt: skip
        return rows

    def plot(self, rows: list[dict[str, str]], meshes: list[str], save: Save) -> None:
        import matplotlib.pyplot as plt

        budgets = np.linspace(0.25, BUDGET, 64)
        curves = anytime_curves(rows, budgets)
        settings_ = sorted({r["setting"] for r in rows})
        fig, grid = plt.subplots(len(settings_), len(meshes), figsize=(3.6 * len(meshes), 3.0 * len(settings_)),
                                 squeeze=False)  # fmt: skip
        for i, setting in enumerate(settings_):
            for j, mesh in enumerate(meshes):
                ax = grid[i, j]
                for method, colour in (("graspkit", "tab:blue"), ("sampling", "tab:orange")):
                    c = curves.get((mesh, setting, method))
                    if c is None:
                        continue
                    q1, med, q3 = np.percentile(c, [25, 50, 75], axis=0)
                    ax.plot(budgets, med, color=colour, label=f"{method} (median of {len(c)})")
                    ax.fill_between(budgets, q1, q3, color=colour, alpha=0.25)
                ax.axvline(0.5, color="grey", lw=0.6, ls=":")
                ax.set(title=f"{mesh}, {setting}", xlabel="wall time (s)", ylabel="best feasible Q")
                ax.grid(alpha=0.3)
                ax.legend(fontsize=7, loc="lower right")
        save(fig, "anytime")


def anytime_curves(rows: list[dict[str, str]], budgets: np.ndarray) -> dict[tuple[str, str, str], np.ndarray]:
    """(mesh, setting, method) -> (seeds, budgets) best Q reached by each budget (0 before the first result)."""
    out: dict[tuple[str, str, str], list[np.ndarray]] = {}
    traj: dict[tuple[str, str, str, str], list[tuple[float, float]]] = {}
    for r in rows:
        traj.setdefault((r["mesh"], r["setting"], r["method"], r["seed"]), []).append(
            (float(r["seconds"]), float(r["quality"]))
        )
    for (mesh, setting, method, _), points in traj.items():
        points.sort()
        t = np.array([p[0] for p in points])
        q = np.array([p[1] for p in points])
        idx = np.searchsorted(t, budgets, side="right") - 1
        out.setdefault((mesh, setting, method), []).append(np.where(idx >= 0, q[np.maximum(idx, 0)], 0.0))
    return {k: np.stack(v) for k, v in out.items()}
