"""Sec. V-B (Fig. 7): ring-1 neighbourhood sizes per level of a deep hierarchy."""

from __future__ import annotations

from typing import Any

import numpy as np

from graspkit.study.base import Config, Experiment, Save, Setting, Task, hierarchy_of
from graspkit.study.plots import _axes
from graspkit.study.store import _group


class Neighbors(Experiment):
    name = "neighbors"
    reproduces = "Sec. V-B, Fig. 7"

    def settings(self, cfg: Config) -> list[Setting]:
        return [("rings", "neighbors", {"levels": cfg.levels[0] if cfg.levels else 10})]

    def task_count(self, params: dict[str, Any], cfg: Config) -> int:
        return 1

    def execute(self, task: Task) -> list[dict[str, Any]]:
        p = task.params
        h = hierarchy_of(task.mesh, p["levels"], p["top_faces"])
        rows = []
        for lv, level in enumerate(h.levels):
            sizes = np.diff(level.adjacency.indptr)  # ring-1 neighbours, the face itself excluded
            q = np.percentile(sizes, [0, 25, 50, 75, 100])
            rows.append({"method": "ring1", "levels": len(h.levels) - 1, "level": lv, "n_faces": level.n_faces,
                         "nb_min": q[0], "nb_q1": q[1], "nb_median": q[2], "nb_q3": q[3], "nb_max": q[4],
                         "nb_mean": float(sizes.mean())})  # fmt: skip
        return rows

    def groups(self, rows: list[dict[str, str]]) -> list[dict[str, Any]]:
        """One group per mesh and level: the ring-1 size statistics."""
        return [
            {"mesh": r["mesh"], "level": int(r["level"]), "faces": int(r["n_faces"]),
             **{k: float(r[f"nb_{k}"]) for k in ("min", "q1", "median", "q3", "max", "mean")}}
            for r in rows
        ]  # fmt: skip

    def plot(self, rows: list[dict[str, str]], meshes: list[str], save: Save) -> None:
        by_mesh = _group(rows, "mesh")
        fig, axes = _axes(len(meshes))
        for ax, mesh in zip(axes, meshes, strict=True):
            g = sorted(by_mesh[(mesh,)], key=lambda r: int(r["level"]))
            stats = [{"med": float(r["nb_median"]), "q1": float(r["nb_q1"]), "q3": float(r["nb_q3"]),
                      "whislo": float(r["nb_min"]), "whishi": float(r["nb_max"]), "mean": float(r["nb_mean"]),
                      "label": r["level"]} for r in g]  # fmt: skip
            ax.bxp(stats, showmeans=True, showfliers=False)
            ax.set(title=f"{mesh}: ring-1 sizes (Fig. 7)", xlabel="level", ylabel="faces in ring 1")
            ax.grid(axis="y", alpha=0.3)
        save(fig, "fig7-ring1")
