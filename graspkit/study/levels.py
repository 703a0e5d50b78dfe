"""Sec. V-A (Figs. 4-6): the number of coarsening steps u against reachability, Q and climbing steps."""

from __future__ import annotations

from typing import Any

import numpy as np

from graspkit.study.base import Config, Experiment, Save, Setting, ml
from graspkit.study.plots import _axes, _box, _setting_key
from graspkit.study.store import _group, _num, steps_table

#: the coarsening steps compared (Sec. V-A)
LEVEL_STEPS = [0, 1, 2, 3, 4, 6, 8, 10]


class Levels(Experiment):
    name = "levels"
    reproduces = "Sec. V-A, Figs. 4-6"

    def settings(self, cfg: Config) -> list[Setting]:
        return [(f"u={lv}", "multilevel", ml(lv, 0.5, "1")) for lv in (cfg.levels or LEVEL_STEPS)]

    def summarize(self, rows: list[dict[str, str]], summary: dict[str, Any]) -> None:
        summary["steps"] = {m: steps_table(g) for (m,), g in _group(rows, "mesh").items()}

    def plot(self, rows: list[dict[str, str]], meshes: list[str], save: Save) -> None:
        import matplotlib.pyplot as plt

        by_mesh = _group(rows, "mesh")
        fig, axes = _axes(1, 1.6 * len(meshes) + 3)
        ax = axes[0]
        settings_ = sorted({r["setting"] for r in rows}, key=_setting_key)
        width = 0.8 / len(meshes)
        for j, mesh in enumerate(meshes):
            g = _group(by_mesh[(mesh,)], "setting")
            share = [100 * float(_num(g.get((s,), []), "reachable").mean()) if (s,) in g else 0 for s in settings_]
            ax.bar(np.arange(len(settings_)) + j * width, share, width, label=mesh)
        ax.set_xticks(np.arange(len(settings_)) + 0.4 - width / 2, [s.split("=")[1] for s in settings_])
        ax.set(xlabel="coarsening steps", ylabel="reachable grasps (%)", ylim=(0, 105), title="Fig. 4: reachable share")
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
        save(fig, "fig4-reachable")
        fig, axes = _axes(len(meshes))
        for ax, mesh in zip(axes, meshes, strict=True):
            g = _group([r for r in by_mesh[(mesh,)] if r["reachable"] == "1"], "setting")
            _box(ax, [_num(g.get((s,), []), "quality") for s in settings_], [s.split("=")[1] for s in settings_])
            ax.set(title=mesh, xlabel="coarsening steps", ylabel="Q")
        fig.suptitle("Fig. 5: Q of the reachable grasps (r = 0.5, eta = 1)")
        save(fig, "fig5-quality")
        fig, grid = plt.subplots(len(meshes), 1, figsize=(9.0, 3.0 * len(meshes)), squeeze=False)
        for ax, mesh in zip(grid[:, 0], meshes, strict=True):
            table = steps_table(by_mesh[(mesh,)])
            us = sorted(table, key=int, reverse=True)
            cols = sorted({int(lv) for t in table.values() for lv in t}, reverse=True)
            cells = [[f"{table[u][str(c)]['max']}/{table[u][str(c)]['mean']:.1f}" if str(c) in table[u] else ""
                      for c in cols] for u in us]  # fmt: skip
            ax.axis("off")
            t = ax.table(cells, rowLabels=[f"u={u}" for u in us], colLabels=[f"L{c}" for c in cols], loc="center")
            t.auto_set_font_size(False)
            t.set_fontsize(8)
            t.scale(1.0, 1.3)
            ax.set_title(f"{mesh}: max/avg hill-climbing steps per level (Fig. 6)")
        save(fig, "fig6-steps")
