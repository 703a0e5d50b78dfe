"""The report's 3D figures: scenes of the grasp, path, hierarchy and landscape, and their labels."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from graspkit import render as rd
from graspkit.hierarchy import Hierarchy, Level
from graspkit.plugin import registry
from graspkit.reachability import penalty
from graspkit.report.certificate import certificate_of, summary
from graspkit.report.document import Report, final_faces, searched_run
from graspkit.report.views import FOV, camera_for, choose_views, visible_in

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


MARKER = 0.045  # marker radius, normalised units (object radius 1)


LANDSCAPE_CHUNK = 512


def contact_color(i: int) -> tuple[float, float, float]:
    return PALETTE[i % len(PALETTE)]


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
    grasp = final_faces(doc["runs"][0], hierarchy)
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


def tracks(doc: dict[str, Any], hierarchy: Hierarchy) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Per contact: waypoints on the original mesh (K, 3), their outward normals (K, 3), their level
    (K,) and whether a jump reached them (K,): a kick's start or the best grasp met, not a step.

    Each level's grasps are face midpoints of that level; they are laid onto level 0 by projecting
    onto the plane of the nearest level-0 face and lifting slightly, so tracks sit on the surface.
    The run is `searched_run`'s (the best with a search path); no tracks when no run has one.
    """
    run = searched_run(doc)
    if run is None:
        return []
    m = len(run["levels"][0]["path"][0])
    out = []
    for j in range(m):
        pts, lvls, jumped = [], [], []
        for lv in sorted(run["levels"], key=lambda r: -r["level"]):
            level = hierarchy.levels[lv["level"]]
            jumps = set(lv.get("jumps", []))
            for k, g in enumerate(lv["path"]):
                pts.append(level.midpoints[g[j]])
                lvls.append(lv["level"])
                jumped.append(k in jumps)
        p, n = onto_surface(np.asarray(pts), hierarchy.levels[0])
        out.append((p, n, np.asarray(lvls), np.asarray(jumped, dtype=bool)))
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


Job = tuple[rd.Scene, rd.Camera, list[str], list[tuple[float, float, str, tuple[float, float, float]]], Any]


def build_jobs(doc: dict[str, Any], hierarchy: Hierarchy, width: int, height: int, report: Report) -> dict[str, Job]:
    """Every 3D image: its scene, camera, caption, labels and optional 2D overlay."""
    params = doc["params"]
    opts = quality_options(params)
    mu, edges = float(opts.get("mu", 1.0)), int(opts.get("edges", 8))
    level0 = hierarchy.levels[0]
    faces = final_faces(doc["runs"][0], hierarchy)
    run = searched_run(doc) or {"levels": [], "seed": doc["runs"][0].get("seed")}
    # a certify's branch and bound met a better grasp than the search: the path is the search's best
    not_best = [] if run is doc["runs"][0] else ["of the best searched run (the best grasp: the branch and bound's)"]
    pts, inward = level0.midpoints[faces], level0.normals[faces]
    outward = -inward
    m = len(faces)
    g = doc["grasp"]
    scores = f"Q {g['quality']:.4f}  R {g['reachability']:.3f} (bound {params['reach']})  theta {g['objective']:.4f}"
    cert = certificate_of(doc)
    caption = [scores] if cert is None else [scores, summary(cert)]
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
        jobs[name] = (base, cam, [f"grasp, view {k}/3", *caption], labels, None)
        report.contacts[name], report.visible[name] = pts, vis

    # 2. the search path of each contact through the levels (Fig. 12)
    tr = tracks(doc, hierarchy)
    if tr:  # no run with a search path: no path images
        top = len(hierarchy.levels) - 1
        scene = rd.Scene([object_geometry(level0)])
        for j, (p, _, lv, jumped) in enumerate(tr):
            color = contact_color(j)
            for lvl in sorted(set(lv.tolist()), reverse=True):
                seg_idx = np.flatnonzero(lv == lvl)
                lo = max(0, seg_idx[0] - 1)  # join to the previous level's last waypoint
                tone = shade(color, 0.6 * lvl / max(1, top))
                cuts = [lo] + [int(i) for i in seg_idx if jumped[i]] + [seg_idx[-1] + 1]
                for a, b in zip(cuts[:-1], cuts[1:], strict=True):  # no tube across a jump
                    if b - a > 1:
                        scene.add(rd.tube(densify(p[a:b], level0), 0.010, tone))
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
            end_out = np.array([t[1][-1] for t in tr]) if not_best else -level0.normals[faces]
            vis = visible_in(cam, ends, end_out, level0)
            jobs[f"path_{k}.png"] = (
                scene,
                cam,
                [
                    f"search path, view {k}/2: {steps} hill-climbing steps over {top + 1} levels",
                    f"pale: coarse level {top} ... full colour: level 0 (big marker: final contact)",
                    *not_best,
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
    by_level = {lv["level"]: lv["end_faces"] for lv in run["levels"]}
    by_level[0] = faces.tolist()  # the best grasp (the branch and bound's when it beat the search)
    for lv, level in enumerate(hierarchy.levels):
        scene.add(object_geometry(level, offsets[lv]))
        if lv in by_level:
            for j, f in enumerate(by_level[lv]):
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
