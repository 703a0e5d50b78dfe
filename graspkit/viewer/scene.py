"""What the 3D view shows for a `Viewer` state, as plain geometry, and the camera maths of picking.

The glyphs and colours are the report's (`graspkit.report`: the grey object, `contact_glyphs`
with each contact's marker, inward-normal arrow and friction cone in `contact_color(i)`, the
search-path tubes of Fig. 12); the fingertip model (a tinted, see-through sphere or capsule per
contact) and the centre of mass (a dark sphere with a label drawn over the object) are the
viewer's additions, since the report does not draw them. No GUI code: `window.py` turns `Part`s
into Open3D geometries, and the tests check them directly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspkit import render as rd
from graspkit import report
from graspkit.viewer.state import Viewer

#: centre-of-mass marker: radius (normalised units) and colour
COM_RADIUS = 0.035
COM_COLOR = (0.15, 0.15, 0.15)
#: the selected contact's marker is drawn this much larger
SELECTED_SCALE = 1.35
#: opacity of the fingertip model, and of the object in x-ray mode
FINGER_ALPHA = 0.45
XRAY_ALPHA = 0.45


@dataclass
class Part:
    """A named piece of the scene: merged geometry and whether it is drawn see-through."""

    name: str
    geometry: list[rd.Geometry]
    alpha: float = 1.0


def mu_edges(viewer: Viewer) -> tuple[float, int]:
    s = viewer.session.settings
    return float(s.mu), int(s.cone_edges)


def contact_points(viewer: Viewer) -> tuple[np.ndarray, np.ndarray]:
    """Midpoints and inward normals of the shown grasp's contacts on the shown level, (m, 3) each."""
    faces = viewer.faces
    level = viewer.session.hierarchy.levels[viewer.level]
    if faces is None:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return level.midpoints[faces], level.normals[faces]


def parts(viewer: Viewer, xray: bool = False) -> list[Part]:
    """The scene of the shown state: object (the shown level), contacts, path trail, fingertips, COM."""
    session = viewer.session
    level = session.hierarchy.levels[viewer.level]
    out = [Part("object", [report.object_geometry(level)], XRAY_ALPHA if xray else 1.0)]
    pts, inward = contact_points(viewer)
    mu, edges = mu_edges(viewer)
    glyphs: list[rd.Geometry] = []
    for i in range(len(pts)):
        glyphs += report.contact_glyphs(pts[i], inward[i], report.contact_color(i), mu, edges)
        if i == viewer.selected:
            glyphs.append(rd.sphere(pts[i], report.MARKER * SELECTED_SCALE, report.contact_color(i)))
    glyphs += trail_geometry(viewer)
    if glyphs:
        out.append(Part("contacts", rd.merge(glyphs)))
    feas = session.feasibility() if session.settings.fingertip else None
    if feas is not None and len(pts):
        out.append(Part("fingertips", rd.merge(fingertip_geometry(pts, inward, feas.finger)), FINGER_ALPHA))
    out.append(Part("com", [rd.sphere(session.hierarchy.center, COM_RADIUS, COM_COLOR)]))
    return out


def trail_geometry(viewer: Viewer) -> list[rd.Geometry]:
    """Each contact's track over the shown level's search path up to the shown grasp (Fig. 12 style)."""
    trail = viewer.trail()
    if len(trail) < 2:
        return []
    level = viewer.session.hierarchy.levels[viewer.level]
    grasps = np.asarray(trail, dtype=np.int64)
    out = []
    for j in range(grasps.shape[1]):
        p, _ = report.onto_surface(level.midpoints[grasps[:, j]], level)
        tone = report.shade(report.contact_color(j), 0.35)
        out.append(rd.tube(p, 0.010, tone))
        out += [rd.sphere(q, 0.018, tone) for q in p[:-1]]
    return out


def fingertip_geometry(points: np.ndarray, inward: np.ndarray, finger: object) -> list[rd.Geometry]:
    """The fingertip model at each contact: a sphere at p + r u (u outward), swept back by its length."""
    from graspkit.collision import fingertip_segments

    tips, backs = fingertip_segments(points, inward, finger)  # type: ignore[arg-type]
    r = float(finger.radius)  # type: ignore[attr-defined]
    out = []
    for i, (tip, back) in enumerate(zip(tips, backs, strict=True)):
        tint = report.shade(report.contact_color(i), 0.3)
        out.append(rd.sphere(tip, r, tint))
        if np.linalg.norm(back - tip) > 1e-9:
            out.append(rd.tube(np.array([tip, back]), r, tint, sides=16))
            out.append(rd.sphere(back, r, tint))
    return out


def labels(viewer: Viewer, xray: bool = False) -> list[tuple[np.ndarray, str, tuple[float, float, float]]]:
    """Text drawn over the scene: 'c1'.. just beyond the tail of each contact's normal arrow (in its
    colour darkened, as the report's labels are) and, in x-ray mode only, 'centre of mass': its
    marker lies inside the object, hidden by the opaque surface, and text drawn over the scene
    would name a marker nobody sees."""
    pts, inward = contact_points(viewer)
    out = [
        (p - 0.47 * n, f"c{i + 1}", report.shade(report.contact_color(i), 0.3, 0.0))
        for i, (p, n) in enumerate(zip(pts, inward, strict=True))
    ]
    if xray:
        out.append((np.asarray(viewer.session.hierarchy.center, float), "centre of mass", COM_COLOR))
    return out


# --------------------------------------------------------------------------- camera


def view_direction(viewer: Viewer, width: int, height: int) -> np.ndarray:
    """The direction to look from, among the report's candidates (`report.fibonacci_directions`):
    the one from which the most contacts' glyphs (a point on the normal arrow) are unoccluded
    (`report.occluded`), then the one facing them best; a 3/4 view when there is no grasp.

    Unlike the report's three views, one view must show every contact if it can, so a contact
    seen edge-on (its arrow and cone in profile) counts as seen."""
    pts, inward = contact_points(viewer)
    if not len(pts):
        d = np.array([0.55, 0.45, 0.7])
        return d / np.linalg.norm(d)
    level = viewer.session.hierarchy.levels[viewer.level]
    outward = -inward
    lifted = pts + 0.2 * outward
    best, key = np.zeros(3), (-1, -np.inf)
    for d in report.fibonacci_directions():
        eye = report.camera_for(d, width, height).eye
        seen = ~report.occluded(lifted, eye, level.vertices, level.faces)
        k = (int(seen.sum()), float(((outward @ d) * seen).sum()))
        if k > key:
            best, key = d, k
    return best


def initial_camera(viewer: Viewer, width: int, height: int) -> rd.Camera:
    """The report's camera (`report.camera_for`) on `view_direction`."""
    return report.camera_for(view_direction(viewer, width, height), width, height)


def project(points: np.ndarray, view: np.ndarray, proj: np.ndarray, width: int, height: int) -> np.ndarray:
    """Pixel coordinates (x right, y down, origin top-left) and NDC depth of world points (N, 3) -> (N, 3),
    for OpenGL-style 4x4 view and projection matrices (what Open3D's camera returns)."""
    p = np.hstack([np.atleast_2d(points), np.ones((len(np.atleast_2d(points)), 1))])
    clip = (np.asarray(proj) @ np.asarray(view) @ p.T).T
    ndc = clip[:, :3] / clip[:, 3:4]
    return np.stack([(ndc[:, 0] + 1) * 0.5 * width, (1 - ndc[:, 1]) * 0.5 * height, ndc[:, 2]], axis=1)


def pixel_ray(
    x: float, y: float, view: np.ndarray, proj: np.ndarray, width: int, height: int
) -> tuple[np.ndarray, np.ndarray]:
    """The world ray (origin at the eye, unit direction) through pixel (x, y) of the view."""
    view = np.asarray(view, float)
    inverse = np.linalg.inv(np.asarray(proj, float) @ view)
    ndc = np.array([2.0 * x / width - 1.0, 1.0 - 2.0 * y / height, 0.5, 1.0])
    p = inverse @ ndc
    eye = np.linalg.inv(view)[:3, 3]
    d = p[:3] / p[3] - eye
    forward = -view[2, :3]  # the camera looks along its -z axis
    d = d if d @ forward >= 0 else -d
    return eye, d / np.linalg.norm(d)


class Picker:
    """Ray casts against each level's mesh (Open3D's RaycastingScene, built once per level)."""

    def __init__(self, viewer: Viewer) -> None:
        self.viewer = viewer
        self._scenes: dict[int, object] = {}

    def face(self, level: int, origin: np.ndarray, direction: np.ndarray) -> int | None:
        """The first face of `level` the ray hits, or None."""
        import open3d as o3d

        if level not in self._scenes:
            lv = self.viewer.session.hierarchy.levels[level]
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(lv.vertices.astype(np.float32), lv.faces.astype(np.uint32))
            self._scenes[level] = scene
        ray = np.concatenate([origin, direction]).astype(np.float32)[None]
        hit = self._scenes[level].cast_rays(o3d.core.Tensor(ray))  # type: ignore[attr-defined]
        prim = int(hit["primitive_ids"].numpy()[0])
        return None if prim == int(o3d.t.geometry.RaycastingScene.INVALID_ID) else prim

    def pick(self, x: float, y: float, view: np.ndarray, proj: np.ndarray, width: int, height: int) -> int | None:
        """The face of the shown level under pixel (x, y)."""
        origin, direction = pixel_ray(x, y, view, proj, width, height)
        return self.face(self.viewer.level, origin, direction)
