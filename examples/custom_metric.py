"""A custom quality metric passed to `graspkit.synthesize` as an object (no package, no entry point).

`EndL1` is graspkit's L1 quality weighted towards contacts near one end of the object, the +x end
of the bean's long axis seen from its centre of mass (a toy preference, e.g. for grasping a tool
by its handle; measured from the centre, so moving the object moves the preference with it). It delegates to `graspkit.quality.L1` and keeps the fast path:
`for_level` returns an evaluator whose bounds stay upper bounds (L1's bound times the contacts'
mean weight, which is positive), so the search still prunes. The conformance checks of `graspkit.testing` run first.

    python examples/custom_metric.py [OUT_DIR]     # writes OUT_DIR/end_l1.json
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import graspkit
from graspkit.quality import L1
from graspkit.settings import DEFAULTS
from graspkit.testing import check_plugin

MESH = Path(__file__).resolve().parent.parent / "meshes" / "bean.off"


def weight(arms: np.ndarray) -> np.ndarray:
    """Per contact, from its arm p - c: 1 at the +x end (x = 1 from the centre), falling linearly to
    0.2 at the -x end; (..., 3) -> (...)."""
    return 0.6 + 0.4 * np.clip(arms[..., 0], -1.0, 1.0)


class EndL1:
    """L1 quality times the mean end weight of the contacts."""

    description = "L1 quality, preferring contacts near the +x end"

    def __init__(self, mu: float = DEFAULTS.mu, edges: int = DEFAULTS.cone_edges) -> None:
        """Defaults: graspkit's settings' (`Settings.mu`, `Settings.cone_edges`); an object given as a strategy is used as built."""
        self.l1 = L1(mu=mu, edges=edges)

    def __call__(self, points: np.ndarray, normals: np.ndarray, center: np.ndarray) -> np.ndarray:
        """(B, m, 3), (B, m, 3), (3,) -> (B,)."""
        return self.l1(points, normals, center) * weight(points - center).mean(axis=1)

    def for_level(self, midpoints: np.ndarray, normals: np.ndarray, center: np.ndarray) -> EndL1Level:
        return EndL1Level(self.l1.for_level(midpoints, normals, center), weight(midpoints - center))


class EndL1Level:
    """Q of (B, m) face grasps of one level, and upper bounds on it (L1's bounds times the same positive weights)."""

    def __init__(self, base, face_weight: np.ndarray) -> None:
        self.base = base
        self.face_weight = face_weight

    def evaluate(self, faces: np.ndarray) -> np.ndarray:
        return self.base.evaluate(faces) * self.face_weight[faces].mean(axis=1)

    def bound(self, faces: np.ndarray, anchor: np.ndarray) -> np.ndarray:
        return self.base.bound(faces, anchor) * self.face_weight[faces].mean(axis=1)


def main(out: Path) -> None:
    check_plugin("quality", EndL1())  # the same checks an installed plugin passes
    out.mkdir(parents=True, exist_ok=True)
    plain = graspkit.synthesize(MESH, fingertip=False)
    preferred = graspkit.synthesize(MESH, quality=EndL1(), fingertip=False)
    for label, result in (("l1", plain), ("end-l1", preferred)):
        g = result.grasp
        print(
            f"{label:9s} faces {g.faces.tolist()}  objective {g.objective:.4f}  "
            f"mean contact x {g.points[:, 0].mean():+.3f}"
        )
    preferred.to_json(out / "end_l1.json")
    print(f"wrote {out / 'end_l1.json'} (params.quality = {preferred.params['quality']!r})")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("examples-out"))
