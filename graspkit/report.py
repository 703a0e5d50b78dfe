"""Off-screen PNG reports of a result: the grasp, the search path, the hierarchy, the landscape, plots.

Figures (paper figure in brackets):

- grasp_1..3.png: the object with each contact's marker, inward normal and friction cone, from three
  viewpoints chosen so that every contact faces the camera unoccluded in at least one of them;
- path_1..2.png: each contact's track through the levels, drawn on the original mesh (Fig. 12);
- hierarchy.png: every level side by side with its face count and its contacts (Fig. 1);
- landscape_1..2.png: level-0 faces coloured by theta while contact 1 visits every face and the
  others stay put (Fig. 2), with a colour legend;
- objective.png, evaluations.png, steps.png: matplotlib plots per level;
- index.html showing all of them with the run's parameters.

Every 3D image is exactly width x height pixels and its `Camera` is kept in `Report.cameras`, so
a test (or a person) can check where a 3D point lands in the picture.
"""

from __future__ import annotations

import html
import json
import os
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graspkit import render as rd
from graspkit.errors import GraspkitError
from graspkit.hierarchy import Hierarchy, Level
from graspkit.plugin import registry
from graspkit.reachability import penalty

#: contact colours: saturated, distinct hues that survive shading (RGB 0..1)
PALETTE = [
    (0.86, 0.10, 0.12),
    (0.10, 0.32, 0.92),
    (0.08, 0.66, 0.20),
    (0.98, 0.55, 0.02),
    (0.60, 0.18, 0.80),
    (0.00, 0.70, 0.80),
    (0.90, 0.15, 0.65),
    (0.55, 0.35, 0.10),
]
OBJECT_GREY = (0.80, 0.80, 0.80)
FOV = 30.0
MARKER = 0.045  # marker radius, normalised units (object radius 1)
LANDSCAPE_CHUNK = 512


def contact_color(i: int) -> tuple[float, float, float]:
    return PALETTE[i % len(PALETTE)]


@dataclass
class Report:
    """What a report wrote and how: files (relative names), renderer used, why 3D is missing."""

    directory: str
    files: list[str] = field(default_factory=list)
    renderer: str | None = None
    missing: str | None = None
    cameras: dict[str, rd.Camera] = field(default_factory=dict)
    contacts: dict[str, np.ndarray] = field(default_factory=dict)  # image -> (m, 3) contact points shown
    visible: dict[str, np.ndarray] = field(default_factory=dict)  # image -> (m,) bool: contact unoccluded


# --- reading a saved result --------------------------------------------------------------------


def load_result(path: str) -> dict[str, Any]:
    """Read and check a graspkit result JSON; GraspkitError naming the file otherwise."""
    if not os.path.exists(path):
        raise GraspkitError(path, "no such file")
    if os.path.isdir(path):
        raise GraspkitError(path, "is a directory, not a result JSON file")
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
    except json.JSONDecodeError as exc:
        raise GraspkitError(path, f"not valid JSON (line {exc.lineno}: {exc.msg})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise GraspkitError(path, f"cannot be read ({exc})") from None
    if not isinstance(doc, dict) or not str(doc.get("schema", "")).startswith("graspkit.result/"):
        raise GraspkitError(path, "not a graspkit result (no 'schema': 'graspkit.result/...')")
    try:
        mesh_path = doc["mesh"]["path"]
        params = doc["params"]
        runs = doc["runs"]
        for key in ("levels", "top_faces", "contacts", "reach", "alpha"):
            params[key]
        for run in runs:
            for lv in run["levels"]:
                lv["level"], lv["path"], lv["end_faces"], lv["faces"]
    except (KeyError, TypeError) as exc:
        raise GraspkitError(path, f"not a complete graspkit result (missing {exc})") from None
    if not isinstance(mesh_path, str) or not runs:
        raise GraspkitError(path, "not a complete graspkit result (no mesh path or no runs)")
    return doc


def rebuild(doc: dict[str, Any], result_path: str | None = None) -> tuple[Any, Hierarchy]:
    """Re-load the result's mesh and its hierarchy (cached) with the result's parameters."""
    from graspkit.cache import load_hierarchy

    where = result_path or "result"
    mesh_path = doc["mesh"]["path"]
    candidates = [mesh_path]
    if result_path and not os.path.isabs(mesh_path):
        candidates.append(os.path.join(os.path.dirname(os.path.abspath(result_path)), mesh_path))
    found = next((c for c in candidates if os.path.isfile(c)), None)
    if found is None:
        raise GraspkitError(where, f"its mesh {mesh_path} does not exist (the report re-loads the mesh)")
    try:
        model, hierarchy, _ = load_hierarchy(found, int(doc["params"]["levels"]), int(doc["params"]["top_faces"]))
    except GraspkitError as exc:
        raise GraspkitError(where, f"its mesh {exc}") from None
    want = doc["mesh"].get("faces_per_level")
    if want is not None and list(want) != hierarchy.faces_per_level:
        raise GraspkitError(
            where, f"mesh {mesh_path} now gives {hierarchy.faces_per_level} faces per level, the result has {want}"
        )
    for run in doc["runs"]:
        for lv in run["levels"]:
            n = hierarchy.levels[lv["level"]].n_faces if lv["level"] < len(hierarchy.levels) else 0
            if not n or any(not 0 <= f < n for g in lv["path"] for f in g):
                raise GraspkitError(where, f"level {lv['level']} path refers to faces that mesh {mesh_path} lacks")
    return model, hierarchy


def final_faces(run: dict[str, Any]) -> np.ndarray:
    """The run's level-0 grasp as level-0 face indices (the result's `grasp.faces` are input indices)."""
    last = min(run["levels"], key=lambda lv: lv["level"])
    return np.asarray(last["end_faces"], dtype=np.int64)


# --- views -------------------------------------------------------------------------------------


def fibonacci_directions(n: int = 96) -> np.ndarray:
    """Near-uniform unit directions, deterministic."""
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = np.pi * (1 + 5**0.5) * k
    r = np.sqrt(1 - z**2)
    return np.stack([r * np.cos(phi), z, r * np.sin(phi)], axis=1)


def occluded(points: np.ndarray, eye: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Whether the segment from each point to the eye crosses a triangle (Moller-Trumbore) -> (N,) bool."""
    tri = vertices[faces]
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    out = np.zeros(len(points), dtype=bool)
    for i, p in enumerate(np.atleast_2d(points)):
        d = eye - p
        dist = np.linalg.norm(d)
        d = d / dist
        h = np.cross(d, e2)
        a = np.einsum("ij,ij->i", e1, h)
        ok = np.abs(a) > 1e-12
        f = np.where(ok, 1.0 / np.where(ok, a, 1.0), 0.0)
        s = p - v0
        u = f * np.einsum("ij,ij->i", s, h)
        q = np.cross(s, e1)
        v = f * (q @ d)
        t = f * np.einsum("ij,ij->i", e2, q)
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-6) & (t < dist)
        out[i] = bool(hit.any())
    return out


def camera_distance(width: int, height: int, radius: float = 1.0, fov: float = FOV) -> float:
    """Distance at which a sphere of `radius` (plus a margin) fits the view both ways."""
    half_v = np.radians(fov) / 2
    half_h = np.arctan(np.tan(half_v) * width / height)
    return 1.12 * radius / np.sin(min(half_v, half_h))


def camera_for(
    direction: np.ndarray, width: int, height: int, center: np.ndarray | None = None, radius: float = 1.0
) -> rd.Camera:
    """A camera on `direction` from the centre looking back at it, world y up where possible."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    up = np.array([0.0, 1.0, 0.0]) if abs(d[1]) < 0.95 else np.array([0.0, 0.0, 1.0])
    c = np.zeros(3) if center is None else np.asarray(center, float)
    dist = camera_distance(width, height, radius)
    return rd.Camera(c + dist * d, c, up, FOV, width, height, near=max(0.05, dist - 3 * radius), far=dist + 3 * radius)


def view_scores(
    points: np.ndarray, outward: np.ndarray, level: Level, directions: np.ndarray, width: int, height: int
) -> np.ndarray:
    """(D, N): how well each point is seen from each direction: cos(normal, view) if unoccluded, else 0."""
    scores = np.zeros((len(directions), len(points)))
    lifted = points + 0.01 * outward
    for k, d in enumerate(directions):
        facing = outward @ d
        cand = facing > 0.05
        if not cand.any():
            continue
        eye = camera_for(d, width, height).eye
        vis = ~occluded(lifted[cand], eye, level.vertices, level.faces)
        scores[k, np.flatnonzero(cand)] = np.where(vis, facing[cand], 0.0)
    return scores


def choose_views(
    points: np.ndarray, outward: np.ndarray, level: Level, n: int, width: int, height: int
) -> list[np.ndarray]:
    """`n` view directions, greedily covering every point well and at least 45 degrees apart."""
    dirs = fibonacci_directions()
    scores = view_scores(points, outward, level, dirs, width, height)
    best = np.zeros(len(points))
    chosen: list[int] = []
    for _ in range(n):
        gain = np.maximum(scores - best, 0).sum(axis=1) + 0.15 * scores.sum(axis=1)
        for c in chosen:
            gain[dirs @ dirs[c] > np.cos(np.radians(45))] = -np.inf
        k = int(np.argmax(gain))
        chosen.append(k)
        best = np.maximum(best, scores[k])
    return [dirs[k] for k in chosen]


def visible_in(camera: rd.Camera, points: np.ndarray, outward: np.ndarray, level: Level) -> np.ndarray:
    """Which points face `camera` and are not hidden by the mesh."""
    facing = np.einsum("ij,ij->i", outward, camera.eye - points)
    vis = ~occluded(points + 0.01 * outward, camera.eye, level.vertices, level.faces)
    return (facing > 0) & vis


# --- scene pieces ------------------------------------------------------------------------------


def shade(color: tuple[float, float, float], toward: float, target: float = 1.0) -> tuple[float, float, float]:
    """Blend a colour toward white (target 1) or black (target 0)."""
    c = np.asarray(color, float)
    return tuple((c + (target - c) * toward).tolist())  # type: ignore[return-value]


def contact_glyphs(
    point: np.ndarray, inward: np.ndarray, color: tuple[float, float, float], mu: float, edges: int
) -> list[rd.Geometry]:
    """Marker, inward-normal arrow (pointing into the object) and friction cone of one contact."""
    out = -np.asarray(inward, float) / np.linalg.norm(inward)
    parts = [rd.sphere(point, MARKER, color)]
    dark = shade(color, 0.45, 0.0)
    tail, head_base, tip = point + 0.42 * out, point + 0.14 * out, point + MARKER * out
    parts.append(rd.tube(np.array([tail, head_base]), 0.011, dark))
    parts.append(rd.cone(tip, head_base, 0.032, dark))
    # friction cone: apex at the contact, opening outward with half-angle atan(mu), k edges
    height = 0.26
    u, w = rd._frame(out)
    t = 2 * np.pi * np.arange(max(edges, 3)) / max(edges, 3)
    rim = point + height * out + height * mu * (np.cos(t)[:, None] * u + np.sin(t)[:, None] * w)
    light = shade(color, 0.35)
    for r in rim:
        parts.append(rd.tube(np.array([point, r]), 0.005, light, sides=6))
    parts.append(rd.tube(np.vstack([rim, rim[:1]]), 0.005, light, sides=6))
    return parts


def object_geometry(level: Level, offset: np.ndarray | None = None, colors: np.ndarray | None = None) -> rd.Geometry:
    v = level.vertices + (0 if offset is None else offset)
    return rd.flat_mesh(v, level.faces, OBJECT_GREY if colors is None else colors)


# --- 2D overlays -------------------------------------------------------------------------------


def _font(size: int) -> Any:
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


def annotate(
    image: np.ndarray, lines: list[str], labels: list[tuple[float, float, str, tuple[float, float, float]]] = ()
) -> Any:
    """A PIL image with a caption (top-left) and coloured text labels at pixel positions."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(image)
    draw = ImageDraw.Draw(img)
    size = max(11, image.shape[0] // 32)
    font = _font(size)
    y = 4
    for line in lines:
        draw.text((6, y), line, fill=(20, 20, 20), font=font)
        y += int(size * 1.25)
    for x, yy, text, color in labels:
        rgb = tuple(int(round(255 * c)) for c in shade(color, 0.3, 0.0))
        if "\n" in text:  # a centred block under a panel: x is its centre
            draw.multiline_text(
                (x, yy),
                text,
                fill=rgb,
                font=font,
                anchor="ma",
                align="center",
                stroke_width=2,
                stroke_fill=(255, 255, 255),
            )
        else:
            draw.text((x, yy), text, fill=rgb, font=font, stroke_width=2, stroke_fill=(255, 255, 255))
    return img


def colorbar(img: Any, vmin: float, vmax: float, cmap: Any, title: str) -> None:
    """Draw a vertical colour legend with labelled ends and middle on the right of `img`."""
    from PIL import ImageDraw

    w, h = img.size
    draw = ImageDraw.Draw(img)
    size = max(11, h // 32)
    font = _font(size)
    bar_w, top, bottom = max(10, w // 50), int(0.18 * h), int(0.85 * h)
    label_w = int(draw.textlength(f"{-abs(vmax) - abs(vmin):.3f}", font=font)) + 8
    x0 = w - bar_w - label_w - 6
    for y in range(top, bottom):
        frac = 1 - (y - top) / max(1, bottom - top - 1)
        rgb = tuple(int(round(255 * c)) for c in cmap(frac)[:3])
        draw.line([(x0, y), (x0 + bar_w, y)], fill=rgb)
    draw.rectangle([x0, top, x0 + bar_w, bottom], outline=(40, 40, 40))
    for frac in (0.0, 0.5, 1.0):
        y = bottom - frac * (bottom - top)
        draw.text((x0 + bar_w + 4, y - size / 2), f"{vmin + frac * (vmax - vmin):.3f}", fill=(20, 20, 20), font=font)
    draw.text((x0 - 4, top - 1.4 * size), title, fill=(20, 20, 20), font=font)


# --- figures -----------------------------------------------------------------------------------


def quality_options(params: dict[str, Any]) -> dict[str, Any]:
    opts = params.get("options", {}).get("quality")
    if opts is not None:
        return dict(opts)
    return {"mu": params.get("mu", 1.0), "edges": params.get("cone_edges", 8)}


def landscape(doc: dict[str, Any], hierarchy: Hierarchy, contact: int = 0) -> np.ndarray:
    """theta of every level-0 face as contact `contact` of the best grasp moves there, others fixed (F,)."""
    params = doc["params"]
    quality = registry.create("quality", params.get("quality", "l1"), **quality_options(params))
    reach = registry.create(
        "reachability", params.get("reachability", "centroid"), **params.get("options", {}).get("reachability", {})
    )
    level = hierarchy.levels[0]
    grasp = final_faces(doc["runs"][0])
    n = level.n_faces
    theta = np.empty(n)
    for start in range(0, n, LANDSCAPE_CHUNK):
        idx = np.arange(start, min(n, start + LANDSCAPE_CHUNK))
        rows = np.tile(grasp, (len(idx), 1))
        rows[:, contact] = idx
        pts, nrm = level.midpoints[rows], level.normals[rows]
        q = np.asarray(quality(pts, nrm, hierarchy.center), dtype=np.float64)
        theta[idx] = q - penalty(reach(pts), float(params["reach"]), float(params["alpha"]))
    return theta


def tracks(doc: dict[str, Any], hierarchy: Hierarchy) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per contact: waypoints on the original mesh (K, 3), their outward normals (K, 3), their level (K,).

    Each level's grasps are face midpoints of that level; they are laid onto level 0 by projecting
    onto the plane of the nearest level-0 face and lifting slightly, so tracks sit on the surface.
    """
    run = doc["runs"][0]
    m = len(run["levels"][0]["path"][0])
    out = []
    for j in range(m):
        pts, lvls = [], []
        for lv in sorted(run["levels"], key=lambda r: -r["level"]):
            level = hierarchy.levels[lv["level"]]
            for g in lv["path"]:
                pts.append(level.midpoints[g[j]])
                lvls.append(lv["level"])
        p, n = onto_surface(np.asarray(pts), hierarchy.levels[0])
        out.append((p, n, np.asarray(lvls)))
    return out


def onto_surface(points: np.ndarray, level: Level, lift: float = 0.012) -> tuple[np.ndarray, np.ndarray]:
    """Project points onto the plane of their nearest face (by midpoint) and lift along its normal."""
    from scipy.spatial import cKDTree

    _, idx = cKDTree(level.midpoints).query(points)
    outward = -level.normals[idx]
    depth = np.einsum("ij,ij->i", points - level.midpoints[idx], outward)
    return points - depth[:, None] * outward + lift * outward, outward


def densify(points: np.ndarray, level: Level, step: float = 0.04) -> np.ndarray:
    """Subdivide a polyline and lay every sample onto the surface, so long jumps hug the object."""
    out = [points[0]]
    for a, b in zip(points[:-1], points[1:], strict=True):
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        seg = a + (b - a) * (np.arange(1, k + 1) / k)[:, None]
        out.extend(seg)
    p = np.asarray(out)
    if len(p) > 2:
        p[1:-1] = onto_surface(p[1:-1], level)[0]
    return p


def write(
    doc: dict[str, Any],
    hierarchy: Hierarchy,
    out_dir: str,
    renderer: str = "auto",
    width: int = 800,
    height: int = 600,
    log: Callable[[str], None] = lambda msg: None,
) -> Report:
    """Write the report into `out_dir` (created if needed) atomically: all files or none."""
    check_out_dir(out_dir)
    if renderer != "auto" and renderer not in rd.available():
        raise GraspkitError(
            "--renderer", f"unknown renderer {renderer!r}; available: auto, {', '.join(rd.available())}"
        )
    parent = os.path.dirname(os.path.abspath(out_dir))
    remove_stale(parent)
    tmp = tempfile.mkdtemp(prefix=f".graspkit-report-{os.getpid()}-", dir=parent)
    try:
        report = Report(out_dir)
        jobs = build_jobs(doc, hierarchy, width, height, report)
        images = render_jobs(jobs, renderer, report, log)
        for name, (_, camera, caption, labels, extra) in jobs.items():
            if images is None:
                break
            img = annotate(images[name], caption, labels)
            if extra is not None:
                extra(img)
            img.save(os.path.join(tmp, name), optimize=False)
            report.files.append(name)
            report.cameras[name] = camera
        if images is None:
            report.cameras.clear()
            report.contacts.clear()
            report.visible.clear()
        report.files += plots(doc, tmp, width, height)
        with open(os.path.join(tmp, "index.html"), "w", encoding="utf-8") as fh:
            fh.write(index_html(doc, report))
        report.files.append("index.html")
        publish(tmp, out_dir, report.files)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return report


def remove_stale(parent: str) -> None:
    """Delete the temporary report directories in `parent` left by graspkit processes that died
    (killed while building a report); their names carry the process id."""
    import re

    try:
        names = os.listdir(parent)
    except OSError:
        return
    for name in names:
        match = re.fullmatch(r"\.graspkit-report-(\d+)-.+", name)
        if match is None:
            continue
        try:
            os.kill(int(match.group(1)), 0)
            continue  # still running: not ours to remove
        except ProcessLookupError:
            shutil.rmtree(os.path.join(parent, name), ignore_errors=True)
        except (PermissionError, OverflowError):
            continue


def check_out_dir(out_dir: str) -> None:
    """Fail before any work if the report directory cannot be made or written."""
    parent = os.path.dirname(os.path.abspath(out_dir))
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise GraspkitError(out_dir, "exists and is not a directory")
    if not os.path.isdir(parent):
        raise GraspkitError(out_dir, "parent directory does not exist")
    target = out_dir if os.path.isdir(out_dir) else parent
    if not os.access(target, os.W_OK):
        raise GraspkitError(out_dir, "directory is not writable")
    if not out_dir or len(os.path.basename(os.path.abspath(out_dir))) > 200:
        raise GraspkitError(out_dir or "--report", "empty or too long a directory name")
    try:  # the report is built in a temporary directory beside it: prove that works now
        os.rmdir(tempfile.mkdtemp(prefix=".graspkit-probe-", dir=parent))
    except OSError as exc:
        raise GraspkitError(out_dir, f"cannot write beside it in {parent}: {exc.strerror}") from None


def publish(tmp: str, out_dir: str, files: list[str]) -> None:
    """Put the finished report in place whole: a new directory is renamed into place; an existing
    one is swapped with it in one atomic exchange (Linux renameat2; else two renames), then the
    files of the old directory that are not part of the report are moved back and the rest goes.
    A kill at any moment leaves either the old report or the new one at `out_dir`, never a mix."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it private; a report directory is not
    if not os.path.exists(out_dir):
        os.replace(tmp, out_dir)
        os.makedirs(tmp, exist_ok=True)  # so the caller's cleanup has something to remove
        return
    if not _exchange(tmp, out_dir):
        aside = tempfile.mkdtemp(prefix=".graspkit-old-", dir=os.path.dirname(os.path.abspath(out_dir)))
        os.rmdir(aside)
        os.rename(out_dir, aside)
        os.rename(tmp, out_dir)
        os.rename(aside, tmp)
    ours = set(files)
    for name in os.listdir(tmp):  # `tmp` now holds the old directory: keep what is not the report's
        if name not in ours and not os.path.exists(os.path.join(out_dir, name)):
            os.replace(os.path.join(tmp, name), os.path.join(out_dir, name))


def _exchange(a: str, b: str) -> bool:
    """Atomically swap two paths (renameat2 with RENAME_EXCHANGE); False where unsupported."""
    import ctypes
    import sys

    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    return renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0


Job = tuple[rd.Scene, rd.Camera, list[str], list[tuple[float, float, str, tuple[float, float, float]]], Any]


def build_jobs(doc: dict[str, Any], hierarchy: Hierarchy, width: int, height: int, report: Report) -> dict[str, Job]:
    """Every 3D image: its scene, camera, caption, labels and optional 2D overlay."""
    params = doc["params"]
    opts = quality_options(params)
    mu, edges = float(opts.get("mu", 1.0)), int(opts.get("edges", 8))
    level0 = hierarchy.levels[0]
    run = doc["runs"][0]
    faces = final_faces(run)
    pts, inward = level0.midpoints[faces], level0.normals[faces]
    outward = -inward
    m = len(faces)
    g = doc["grasp"]
    summary = f"Q {g['quality']:.4f}  R {g['reachability']:.3f} (bound {params['reach']})  theta {g['objective']:.4f}"
    jobs: dict[str, Job] = {}

    # 1. the grasp from three viewpoints
    base = rd.Scene([object_geometry(level0)])
    for i in range(m):
        base.geometries += contact_glyphs(pts[i], inward[i], contact_color(i), mu, edges)
    for k, d in enumerate(choose_views(pts, outward, level0, 3, width, height), start=1):
        cam = camera_for(d, width, height)
        vis = visible_in(cam, pts, outward, level0)
        labels = contact_labels(cam, pts, vis)
        name = f"grasp_{k}.png"
        jobs[name] = (base, cam, [f"grasp, view {k}/3", summary], labels, None)
        report.contacts[name], report.visible[name] = pts, vis

    # 2. the search path of each contact through the levels (Fig. 12)
    tr = tracks(doc, hierarchy)
    top = len(hierarchy.levels) - 1
    scene = rd.Scene([object_geometry(level0)])
    for j, (p, _, lv) in enumerate(tr):
        color = contact_color(j)
        for lvl in sorted(set(lv.tolist()), reverse=True):
            seg_idx = np.flatnonzero(lv == lvl)
            lo = max(0, seg_idx[0] - 1)  # join to the previous level's last waypoint
            seg = p[lo : seg_idx[-1] + 1]
            tone = shade(color, 0.6 * lvl / max(1, top))
            if len(seg) > 1:
                scene.add(rd.tube(densify(seg, level0), 0.010, tone))
            for q in p[seg_idx]:
                scene.add(rd.sphere(q, 0.018, tone))
            scene.add(rd.sphere(p[seg_idx[0]], 0.028, tone))
        scene.add(rd.sphere(p[-1], MARKER, color))
    all_p = np.vstack([t[0] for t in tr])
    all_n = np.vstack([t[1] for t in tr])
    ends = np.array([t[0][-1] for t in tr])
    steps = sum(lv["steps"] for lv in run["levels"])
    for k, d in enumerate(choose_views(all_p, all_n, level0, 2, width, height), start=1):
        cam = camera_for(d, width, height)
        vis = visible_in(cam, ends, -level0.normals[faces], level0)
        jobs[f"path_{k}.png"] = (
            scene,
            cam,
            [
                f"search path, view {k}/2: {steps} hill-climbing steps over {top + 1} levels",
                f"pale: coarse level {top} ... full colour: level 0 (big marker: final contact)",
            ],
            contact_labels(cam, ends, vis),
            None,
        )

    # 3. the hierarchy side by side (Fig. 1)
    n_lv = len(hierarchy.levels)
    view = choose_views(pts, outward, level0, 1, width, height)[0]
    probe = camera_for(view, width, height)
    right, up, _ = probe.basis()
    spacing = 2.25
    scene = rd.Scene()
    offsets = [right * spacing * (lv - (n_lv - 1) / 2) for lv in range(n_lv)]
    by_level = {lv["level"]: lv for lv in run["levels"]}
    for lv, level in enumerate(hierarchy.levels):
        scene.add(object_geometry(level, offsets[lv]))
        if lv in by_level:
            for j, f in enumerate(by_level[lv]["end_faces"]):
                scene.add(rd.sphere(level.midpoints[f] + offsets[lv], MARKER * 1.3, contact_color(j)))
    half_w = spacing * n_lv / 2
    aspect = width / height
    fit = max(1.25, half_w / aspect) * 1.08
    dist = fit / np.tan(np.radians(FOV) / 2)
    cam = rd.Camera(view * dist, np.zeros(3), probe.up, FOV, width, height, near=max(0.05, dist - 4), far=dist + 4)
    labels = []
    for lv in range(n_lv):
        x, y, _ = cam.project((offsets[lv] - up * 1.12)[None])[0]
        labels.append((x, y, f"level {lv}\n{hierarchy.levels[lv].n_faces} faces", (0.1, 0.1, 0.1)))
    jobs["hierarchy.png"] = (
        scene,
        cam,
        [
            f"hierarchy: {n_lv} levels, {' > '.join(str(n) for n in hierarchy.faces_per_level)} faces; markers: each level's result"
        ],
        labels,
        None,
    )

    # 4. the objective landscape (Fig. 2)
    import matplotlib

    cmap = matplotlib.colormaps["viridis"]
    theta = landscape(doc, hierarchy, 0)
    vmax = float(theta.max())
    vmin = float(min(np.percentile(theta, 2), vmax - 1e-6))
    colors = cmap(np.clip((theta - vmin) / (vmax - vmin), 0, 1))[:, :3]
    scene = rd.Scene([object_geometry(level0, colors=colors)])
    for i in range(m):
        scene.add(rd.sphere(pts[i], MARKER * (1.2 if i == 0 else 1.0), contact_color(i) if i else (1.0, 1.0, 1.0)))
    d0 = choose_views(pts[:1], outward[:1], level0, 1, width, height)[0]
    for k, d in enumerate([d0, -d0], start=1):
        cam = camera_for(d, width, height)
        vis = visible_in(cam, pts, outward, level0)
        jobs[f"landscape_{k}.png"] = (
            scene,
            cam,
            [
                f"objective landscape, view {k}/2: theta as contact 1 visits every face",
                f"contacts 2..{m} fixed; white: contact 1 now; colours clipped below at {vmin:.3f}",
            ],
            contact_labels(cam, pts, vis),
            lambda img, lo=vmin, hi=vmax: colorbar(img, lo, hi, cmap, "theta"),
        )
    return jobs


def contact_labels(
    cam: rd.Camera, pts: np.ndarray, vis: np.ndarray
) -> list[tuple[float, float, str, tuple[float, float, float]]]:
    """'c1', 'c2', ... beside each visible contact's marker."""
    px = cam.project(pts)
    offset = 0.9 * MARKER / np.tan(np.radians(cam.fov) / 2) * cam.height / 2
    out = []
    for i, (x, y, z) in enumerate(px):
        if vis[i]:
            out.append((x + offset / z + 3, y - offset / z - 14, f"c{i + 1}", contact_color(i)))
    return out


def render_jobs(
    jobs: dict[str, Job], renderer: str, report: Report, log: Callable[[str], None]
) -> dict[str, np.ndarray] | None:
    """Render all jobs with the chosen renderer (or the first that works); None if none could."""
    names = list(rd.available()) if renderer == "auto" else [renderer]
    batch = [(scene, cam) for scene, cam, *_ in jobs.values()]
    reasons = []
    for name in names:
        try:
            images = rd.render_batch(name, batch)
        except rd.RenderFailed as exc:
            reasons.append(str(exc))
            continue
        report.renderer = name
        log(f"graspkit: report: rendered {len(images)} 3D images with the {name} renderer")
        return dict(zip(jobs, images, strict=True))
    hints = "; ".join(h for h in (rd.install_hint(n) for n in names) if h)
    report.missing = f"3D images missing: no renderer could start ({'; '.join(reasons)}); to fix: {hints}"
    log(f"graspkit: report: {report.missing}")
    return None


def plots(doc: dict[str, Any], directory: str, width: int, height: int) -> list[str]:
    """objective.png, evaluations.png, steps.png: per-level matplotlib plots (Agg)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    runs = doc["runs"]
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


CAPTIONS = {
    "grasp": "The grasp: contact markers, inward normals (arrows) and friction cones.",
    "path": "Search path: each contact's track through the levels, on the original mesh (cf. Fig. 12).",
    "hierarchy": "The hierarchy: every level with its face count and its contacts (cf. Fig. 1).",
    "landscape": "Objective landscape: theta as contact 1 moves over every face, the others fixed (cf. Fig. 2).",
    "objective": "theta and Q at the end of each level.",
    "evaluations": "Exact quality evaluations per level.",
    "steps": "Hill-climbing steps per level.",
}


def index_html(doc: dict[str, Any], report: Report) -> str:
    """A self-contained page with the figures, the grasp and the run's parameters."""
    e = html.escape
    g = doc["grasp"]
    rows = "".join(f"<tr><th>{e(str(k))}</th><td>{e(json.dumps(v))}</td></tr>" for k, v in doc["params"].items())
    grasp_rows = "".join(
        f"<tr><th>{e(k)}</th><td>{e(json.dumps(g[k]))}</td></tr>"
        for k in ("faces", "quality", "reachability", "objective", "force_closed", "reachable")
        if k in g
    )
    figs = []
    for name in report.files:
        if not name.endswith(".png"):
            continue
        caption = CAPTIONS.get(name.split("_")[0].removesuffix(".png"), "")
        figs.append(
            f'<figure><img src="{e(name)}" alt="{e(name)}"><figcaption>{e(name)}: {e(caption)}</figcaption></figure>'
        )
    note = (
        f"<p class=warn>{e(report.missing)}</p>"
        if report.missing
        else f"<p>3D images rendered off-screen with the <b>{e(str(report.renderer))}</b> renderer.</p>"
    )
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>graspkit report: {e(doc["mesh"]["path"])}</title>
<style>body{{font-family:sans-serif;margin:1.5em;color:#222}} figure{{display:inline-block;margin:.5em;vertical-align:top}}
img{{max-width:100%;border:1px solid #ccc}} figcaption{{font-size:.9em;max-width:40em}} table{{border-collapse:collapse}}
th,td{{border:1px solid #ccc;padding:.2em .6em;text-align:left}} .warn{{color:#a00;font-weight:bold}}</style></head>
<body><h1>graspkit report</h1>
<p>Mesh <code>{e(doc["mesh"]["path"])}</code>, faces per level {e(json.dumps(doc["mesh"].get("faces_per_level")))},
{len(doc["runs"])} run(s), {e(str(doc.get("evaluations", "?")))} evaluations.</p>
{note}
<h2>Best grasp</h2><table>{grasp_rows}</table>
<h2>Figures</h2>
{"".join(figs)}
<h2>Parameters</h2><table>{rows}</table>
</body></html>
"""
