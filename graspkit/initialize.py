"""Initialisers: the top level's starting grasps (Alg. 1, `initialize`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from graspkit.hierarchy import Level


class Random:
    """Uniformly random distinct faces of the top level (Sec. IV-A), one start per seed."""

    description = "uniformly random distinct faces of the top level"

    def __call__(self, level: Level, contacts: int, rng: np.random.Generator, objective: Any) -> np.ndarray:
        ids = allowed_faces(level, objective)
        if contacts > len(ids):
            raise ValueError(f"cannot place {contacts} contacts on {len(ids)} faces")
        return ids[rng.choice(len(ids), size=contacts, replace=False)][None, :].astype(np.int64)


def allowed_faces(level: Level, objective: Any) -> np.ndarray:
    """Indices of the faces a contact may occupy on this level (all, unless restricted)."""
    allowed = getattr(objective, "allowed", None)
    return np.arange(level.n_faces) if allowed is None else np.flatnonzero(allowed)
