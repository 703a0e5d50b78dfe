"""The report's matplotlib plots: objective, evaluations and steps per level."""

from __future__ import annotations

import os
from typing import Any

import numpy as np


def plots(doc: dict[str, Any], directory: str, width: int, height: int) -> list[str]:
    """objective.png, evaluations.png, steps.png: per-level matplotlib plots (Agg)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    # the runs with a search path: a certify's branch and bound grasp (no level records) has no levels to plot
    runs = [r for r in doc["runs"] if r["levels"]] or doc["runs"]
    written = []
    dpi = 100
    figsize = (width / dpi, height / dpi)
    fontsize = max(8, height // 50)

    def level_series(run: dict[str, Any], key: str) -> tuple[list[int], list[float]]:
        lvls = sorted(run["levels"], key=lambda r: -r["level"])
        return [lv["level"] for lv in lvls], [lv[key] for lv in lvls]

    with plt.rc_context({"font.size": fontsize, "svg.hashsalt": "graspkit"}):
        fig, ax = plt.subplots(figsize=figsize, dpi=dpi)
        for i, run in enumerate(runs):
            x, th = level_series(run, "objective")
            _, q = level_series(run, "quality")
            alpha, lw = (1.0, 2.2) if i == 0 else (0.35, 1.0)
            ax.plot(x, th, "o-", color="C0", alpha=alpha, lw=lw, label="theta (best run)" if i == 0 else None)
            ax.plot(x, q, "s--", color="C1", alpha=alpha, lw=lw, label="Q (best run)" if i == 0 else None)
        ax.set_xlabel("level (coarse -> original)")
        ax.set_ylabel("value at the end of the level's hill climb")
        ax.set_title(f"theta and Q per level ({len(runs)} run(s); faint: other runs)")
        ax.invert_xaxis()
        ax.set_xticks(sorted({lv["level"] for r in runs for lv in r["levels"]}))
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(os.path.join(directory, "objective.png"), dpi=dpi, metadata={"Software": None})
        plt.close(fig)
        written.append("objective.png")

        for key, fname, ylabel in (
            ("evaluations", "evaluations.png", "exact quality evaluations"),
            ("steps", "steps.png", "hill-climbing steps"),
        ):
            fig, ax = plt.subplots(figsize=figsize, dpi=dpi)
            n = len(runs)
            bar_w = 0.8 / n
            for i, run in enumerate(runs):
                x, y = level_series(run, key)
                xs = np.asarray(x) + (i - (n - 1) / 2) * bar_w
                bars = ax.bar(
                    xs, y, width=bar_w, color=f"C{i % 10}", label=f"run {i + 1} (seed {run.get('seed', '?')})"
                )
                if n <= 4:
                    ax.bar_label(bars, fmt="%d", fontsize=fontsize * 0.85)
            ax.set_xlabel("level (coarse -> original)")
            ax.set_ylabel(ylabel)
            ax.set_title(f"{ylabel} per level")
            ax.invert_xaxis()
            ax.set_xticks(sorted({lv["level"] for r in runs for lv in r["levels"]}))
            ax.grid(alpha=0.3, axis="y")
            if n <= 10:
                ax.legend()
            fig.tight_layout()
            fig.savefig(os.path.join(directory, fname), dpi=dpi, metadata={"Software": None})
            plt.close(fig)
            written.append(fname)
    return written
