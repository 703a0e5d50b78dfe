"""Where the report's cameras look from: view directions that show every contact unoccluded."""

from __future__ import annotations

import numpy as np

from graspkit import render as rd
from graspkit.hierarchy import Level

FOV = 30.0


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
