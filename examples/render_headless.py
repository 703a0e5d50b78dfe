"""Render one grasp to a PNG without a display: the object, each contact's marker, normal and friction cone.

`graspkit.render` builds scenes from numpy arrays (`flat_mesh`, `sphere`, `tube`, `cone`) and
renders them with a registered renderer (`open3d` off-screen, or `osmesa` with
`pip install 'graspkit[osmesa]'`) in a child process, so a broken graphics driver is an error
message, not a crash. The contact glyphs are the report's own (`graspkit.report.figures`).

    python examples/render_headless.py [OUT_DIR]    # writes OUT_DIR/grasp.png
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib.image

import graspkit
from graspkit import render
from graspkit.report.figures import contact_color, contact_glyphs
from graspkit.report.views import camera_for

MESH = Path(__file__).resolve().parent.parent / "meshes" / "bean.off"


def scene_of(mesh: graspkit.Mesh, grasp: graspkit.Grasp, mu: float) -> render.Scene:
    """The object in grey and every contact's glyphs, in the normalised frame."""
    scene = render.Scene()
    scene.add(render.flat_mesh(mesh.vertices, mesh.faces, [0.78, 0.78, 0.8]))
    for i, (point, normal) in enumerate(zip(grasp.points, grasp.normals, strict=True)):
        for part in contact_glyphs(point, normal, contact_color(i), mu, 8):
            scene.add(part)
    return scene


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    mesh = graspkit.load(MESH)
    result = graspkit.synthesize(mesh, fingertip=False)
    scene = scene_of(mesh, result.grasp, result.params["mu"])
    # look from the side the contacts face, on average
    direction = -result.grasp.normals.mean(axis=0) + [0.3, 0.4, 0.5]
    camera = camera_for(direction, 480, 360)
    errors = []
    for name in render.available():  # graspkit's own renderers first
        try:
            image = render.render_batch(name, [(scene, camera)])[0]
        except render.RenderFailed as e:
            errors.append(f"{name}: {e}")
            continue
        matplotlib.image.imsave(out / "grasp.png", image)
        print(f"rendered with {name}: {image.shape[1]}x{image.shape[0]} -> {out / 'grasp.png'}")
        return
    raise SystemExit("no renderer could start: " + "; ".join(errors))


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("examples-out"))
