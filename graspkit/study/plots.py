"""The study's figures, in the style of the paper's (Sec. V)."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from graspkit.files import atomic_write
from graspkit.study import outcomes
from graspkit.study.store import _group, _num, steps_table


def _anytime_figure(rows: list[dict[str, str]], meshes: list[str]) -> Any:
    """Best feasible Q against wall time, graspkit and sampling: median line and quartile band per mesh and r."""
    import matplotlib.pyplot as plt

    budgets = np.linspace(0.25, outcomes.BUDGET, 64)
    curves = outcomes.anytime_curves(rows, budgets)
    settings_ = sorted({r["setting"] for r in rows})
    fig, grid = plt.subplots(
        len(settings_), len(meshes), figsize=(3.6 * len(meshes), 3.0 * len(settings_)), squeeze=False
    )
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
    return fig


def _save(fig: Any, path: str) -> str:
    fig.tight_layout()
    atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=110, bbox_inches="tight"), "wb")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def _axes(n: int, w: float = 4.0, h: float = 3.2) -> tuple[Any, list[Any]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, n, figsize=(w * n, h), squeeze=False)
    return fig, list(axes[0])


def _setting_key(s: str) -> tuple[float, str]:
    v = s.split("=")[-1]
    try:
        return (float(v), s)
    except ValueError:
        return (1.5, s)  # 'adaptive' between eta 1 and 2, as in Fig. 9


def _box(ax: Any, data: list[np.ndarray], labels: list[str]) -> None:
    ax.boxplot([d if len(d) else [np.nan] for d in data], tick_labels=labels, widths=0.6)
    ax.grid(axis="y", alpha=0.3)


def plot(name: str, rows: list[dict[str, str]], out: str, order: list[str] | None = None) -> list[str]:
    """The experiment's PNGs (paper figure style), meshes in `order` first; returns their file names."""
    if not rows:
        return []
    import matplotlib

    matplotlib.use("Agg")
    present = set(r["mesh"] for r in rows)
    meshes = [m for m in (order or []) if m in present]
    meshes += [m for m in dict.fromkeys(r["mesh"] for r in rows) if m not in meshes]
    files: list[str] = []

    def save(fig: Any, suffix: str) -> None:
        files.append(os.path.basename(_save(fig, os.path.join(out, f"{name}-{suffix}.png"))))

    by_mesh = _group(rows, "mesh")
    if name == "anytime":
        save(_anytime_figure(rows, meshes), "anytime")
        return files
    if name in outcomes.NAMES:
        return files
    if name == "neighbors":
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
        return files
    if name == "levels":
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
        import matplotlib.pyplot as plt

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
        return files
    if name == "complexity":
        fig, axes = _axes(1, 1.2 * len(meshes) + 2)
        _box(axes[0], [_num(by_mesh[(m,)], "quality") for m in meshes], meshes)
        axes[0].set(title="Fig. 8: Q per object (r = 1.0)", ylabel="Q")
        save(fig, "fig8-quality")
        return files
    if name in ("neighborhood", "contacts"):
        cols = ["quality", "evaluations", "candidates"] if name == "neighborhood" else ["quality"]
        cols = [c for c in cols if len(_num(rows, c))]  # rows of older CSVs may lack candidates
        import matplotlib.pyplot as plt

        if name == "neighborhood":  # one row of panels per mesh
            fig, grid = plt.subplots(
                len(meshes), len(cols), figsize=(4.0 * len(cols), 3.0 * len(meshes)), squeeze=False
            )
        else:
            fig, grid = plt.subplots(1, len(meshes), figsize=(4.0 * len(meshes), 3.2), squeeze=False)
            grid = grid.T
        for i, mesh in enumerate(meshes):
            g = _group(by_mesh[(mesh,)], "setting")
            order = sorted(g, key=lambda k: _setting_key(k[0]))
            for j, col in enumerate(cols):
                ax = grid[i, j]
                _box(ax, [_num(g[k], col) for k in order], [k[0].split("=")[1] for k in order])
                fig_no = "Fig. 9" if name == "neighborhood" else "Fig. 13"
                ax.set(title=f"{mesh} ({fig_no})", xlabel="eta" if name == "neighborhood" else "contacts m",
                       ylabel={"quality": "Q", "evaluations": "exact hulls computed"}.get(col, "grasps compared"))  # fmt: skip
        save(fig, "fig9-eta" if name == "neighborhood" else "fig13-contacts")
        return files
    if name == "sampling":
        fig, axes = _axes(len(meshes))
        for ax, mesh in zip(axes, meshes, strict=True):
            g = _group(by_mesh[(mesh,)], "method")
            ml, sm = _num(g.get(("multilevel",), []), "quality"), _num(g.get(("sampling",), []), "quality")
            both = np.concatenate([ml, sm]) if len(ml) + len(sm) else np.array([0.0, 1e-3])
            bins = np.linspace(0.9 * float(both.min()), 1.05 * float(both.max()) + 1e-9, 21)
            ax.hist(
                sm,
                bins,
                color="tab:green",
                alpha=0.6,
                label=f"best of batch ({np.mean(_num(g.get(('sampling',), []), 'seconds')):.1f} s)",
            )
            ax.hist(
                ml,
                bins,
                color="tab:blue",
                alpha=0.6,
                label=f"multilevel ({np.mean(_num(g.get(('multilevel',), []), 'seconds')):.1f} s)",
            )
            ax.set(title=f"{mesh} (Fig. 10, r = 0.133)", xlabel="Q", ylabel="runs")
            ax.legend(fontsize=8)
        save(fig, "fig10-sampling")
        return files
    if name == "heuristic":
        fig, axes = _axes(2, 1.2 * len(meshes) + 3)
        data, labels, diffs = [], [], []
        for mesh in meshes:
            g = _group(by_mesh[(mesh,)], "method")
            for k, method in ((1, "closing"), (2, "multilevel")):
                data.append(_num(g.get((method,), []), "quality"))
                labels.append(f"{mesh[:6]}({k})")
            pairs = _group(by_mesh[(mesh,)], "run")
            d = [float(next(r["quality"] for r in p if r["method"] == "multilevel"))
                 - float(next(r["quality"] for r in p if r["method"] == "closing"))
                 for p in pairs.values() if {r["method"] for r in p} >= {"closing", "multilevel"}]  # fmt: skip
            diffs.append(np.array(d))
        _box(axes[0], data, labels)
        axes[0].set(title="Fig. 11: closing (1) vs multilevel (2)", ylabel="Q")
        axes[0].tick_params(axis="x", labelrotation=45)
        _box(axes[1], diffs, meshes)
        axes[1].axhline(0, color="k", lw=0.8)
        axes[1].set(title="Q(multilevel) - Q(closing), same start", ylabel="difference")
        save(fig, "fig11-heuristic")
        return files
    return files
