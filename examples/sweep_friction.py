"""Sweep the friction coefficient mu and the reach bound r, and plot the best grasp's Q (a PNG).

Q_mu (the L1 quality) grows with friction, and a tighter reach bound r (a smaller hand) leaves
fewer and weaker grasps. One hierarchy is built per mesh and cached, so each point of the sweep
costs one search.

    python examples/sweep_friction.py [OUT_DIR]     # writes OUT_DIR/sweep.png and sweep.csv
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no display needed
import matplotlib.pyplot as plt  # noqa: E402

import graspkit  # noqa: E402

MESH = Path(__file__).resolve().parent.parent / "meshes" / "bean.off"
MUS = (0.3, 0.5, 0.7, 1.0)
REACHES = (0.33, 0.5)


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    mesh = graspkit.load(MESH)  # load once, search many times
    settings = graspkit.Settings(fingertip=False)
    rows = []
    for reach in REACHES:
        for mu in MUS:
            g = graspkit.synthesize(mesh, settings, mu=mu, reach=reach).grasp
            rows.append({"reach": reach, "mu": mu, "Q": g.quality, "feasible": g.force_closed and g.reachable})
            print(f"r {reach:<5} mu {mu:<4} Q {g.quality:.4f} feasible {rows[-1]['feasible']}")
    with open(out / "sweep.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for reach in REACHES:
        pts = [(r["mu"], r["Q"]) for r in rows if r["reach"] == reach]
        ax.plot(*zip(*pts, strict=True), marker="o", label=f"r = {reach}")
    ax.set_xlabel("friction coefficient mu")
    ax.set_ylabel("best grasp's Q (L1)")
    ax.set_title(f"{MESH.name}: quality against friction")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "sweep.png", dpi=100)
    print(f"wrote {out / 'sweep.png'} and {out / 'sweep.csv'}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("examples-out"))
