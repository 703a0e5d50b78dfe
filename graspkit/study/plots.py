"""What the study's figures share (the figures themselves live with their experiments)."""

from __future__ import annotations

from typing import Any

import numpy as np

from graspkit.files import atomic_write
from graspkit.study.store import _group, _num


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


def by_setting_boxes(rows: list[dict[str, str]], meshes: list[str], cols: list[str], xlabel: str, fig_no: str,
                     per_mesh_row: bool) -> Any:  # fmt: skip
    """Box plots of `cols` per setting (x: the setting's value), one panel per mesh (and column)."""
    import matplotlib.pyplot as plt

    cols = [c for c in cols if len(_num(rows, c))]  # rows of older CSVs may lack candidates
    by_mesh = _group(rows, "mesh")
    if per_mesh_row:
        fig, grid = plt.subplots(len(meshes), len(cols), figsize=(4.0 * len(cols), 3.0 * len(meshes)), squeeze=False)
    else:
        fig, grid = plt.subplots(1, len(meshes), figsize=(4.0 * len(meshes), 3.2), squeeze=False)
        grid = grid.T
    for i, mesh in enumerate(meshes):
        g = _group(by_mesh[(mesh,)], "setting")
        order = sorted(g, key=lambda k: _setting_key(k[0]))
        for j, col in enumerate(cols):
            ax = grid[i, j]
            _box(ax, [_num(g[k], col) for k in order], [k[0].split("=")[1] for k in order])
            ax.set(title=f"{mesh} ({fig_no})", xlabel=xlabel,
                   ylabel={"quality": "Q", "evaluations": "exact hulls computed"}.get(col, "grasps compared"))  # fmt: skip
    return fig
