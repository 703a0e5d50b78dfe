"""Grasp a `trimesh.Trimesh` directly: no file needed, the grasp comes back in the mesh's own coordinates.

A pipeline that already holds meshes in memory (scans, CAD exports, simulation assets) passes them
straight to `graspkit.synthesize`. Here trimesh builds a capsule of radius 2 cm and length 10 cm
(metres, as a robot would use); graspkit normalises it internally and returns `points_input` in
metres again.

    python examples/grasp_trimesh.py [OUT_DIR]      # writes OUT_DIR/capsule.json
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import trimesh

import graspkit


def main(out: Path) -> None:
    capsule = trimesh.creation.capsule(height=0.10, radius=0.02, count=[24, 24])
    result = graspkit.synthesize(capsule, name="capsule", contacts=3, reach=0.5, restarts=2)
    g = result.grasp
    print(
        f"{len(capsule.faces)} faces; best of {len(result.runs)} runs: Q {g.quality:.4f}, "
        f"force-closed {g.force_closed}, reachable {g.reachable}"
    )
    print("contact points (m):")
    print(np.array2string(g.points_input, precision=4, suppress_small=True))
    # `faces` index the capsule's own triangles, and each contact is its face's centroid
    gap = np.abs(g.points_input - capsule.triangles_center[g.faces]).max()
    print(f"faces {g.faces.tolist()}; largest gap to trimesh's face centroids: {gap:.1e} m")
    out.mkdir(parents=True, exist_ok=True)
    result.to_json(out / "capsule.json")
    print(f"wrote {out / 'capsule.json'}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("examples-out"))
