"""Reachability R(g) (Eq. 1) and the objective theta (Eq. 2)."""

from __future__ import annotations

import numpy as np


def centroid_reach(points: np.ndarray) -> np.ndarray:
    """Eq. (1): mean distance of the contacts to their centroid, (B, m, 3) -> (B,)."""
    p = np.asarray(points, dtype=np.float64)
    return np.linalg.norm(p - p.mean(axis=-2, keepdims=True), axis=-1).mean(axis=-1)


def span_reach(points: np.ndarray) -> np.ndarray:
    """Half the largest pairwise contact distance, (B, m, 3) -> (B,).

    Halved so that the same bound r means the same hand opening 2r as Eq. (1)'s intuition.
    """
    p = np.asarray(points, dtype=np.float64)
    d = np.linalg.norm(p[..., :, None, :] - p[..., None, :, :], axis=-1)
    return 0.5 * d.max(axis=(-1, -2))


def penalty(reachability: np.ndarray, bound: float, alpha: float) -> np.ndarray:
    """The reachability penalty of Eq. (2): exp(alpha (R - r)) - 1 where R > r, else 0."""
    r = np.asarray(reachability, dtype=np.float64)
    return np.where(r > bound, np.expm1(alpha * (r - bound)), 0.0)


def objective(quality: np.ndarray, reachability: np.ndarray, bound: float, alpha: float) -> np.ndarray:
    """theta = Q - penalty(R), Eq. (2)."""
    return np.asarray(quality, dtype=np.float64) - penalty(reachability, bound, alpha)


class Centroid:
    """The paper's reachability, Eq. (1)."""

    description = "mean contact distance to the contacts' centroid (Eq. 1)"

    def __call__(self, points: np.ndarray) -> np.ndarray:
        return centroid_reach(points)


class Span:
    """Half the largest pairwise contact distance: a hand opening model (how wide the fingers spread)."""

    description = "half the largest pairwise contact distance (hand opening)"

    def __call__(self, points: np.ndarray) -> np.ndarray:
        return span_reach(points)
