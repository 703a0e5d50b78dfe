"""What a strategy (built-in or plugin) returns, checked where it enters the search.

A quality that returns one value too few, NaN or text, a reachability model returning negative
values, an initialiser repeating a face or pointing past the mesh: each would otherwise give a
meaningless grasp or an unrelated error deep inside numpy. Every check raises `StrategyFault`
naming the group and the fault; the command line adds the strategy's name and package.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from graspkit.errors import GraspkitError


class StrategyFault(GraspkitError):
    """A strategy returned something its interface does not allow."""

    def __init__(self, group: str, fault: str) -> None:
        super().__init__(group, fault)
        self.group, self.fault = group, fault


def values(
    group: str, out: Any, count: int, what: str, allow_inf: bool = False, low: float | None = None
) -> np.ndarray:
    """A (count,) float array of finite numbers (+inf too when `allow_inf`), each >= `low`."""
    raw = np.asarray(out)
    if raw.dtype.kind not in "iuf":  # text, booleans, objects: refused, never coerced ("0.5" is not a number)
        raise StrategyFault(group, f"{what} returned {raw.dtype} values, not numbers (expected a float array)")
    arr = raw.astype(np.float64)
    if arr.shape != (count,):
        raise StrategyFault(group, f"{what} returned shape {arr.shape} for {count} grasps (expected ({count},))")
    bad = np.isnan(arr) | (np.isinf(arr) if not allow_inf else np.isneginf(arr))
    if bad.any():
        raise StrategyFault(group, f"{what} returned {arr[bad][0]} for grasp {int(np.flatnonzero(bad)[0])}")
    if low is not None and (arr < low).any():
        i = int(np.flatnonzero(arr < low)[0])
        raise StrategyFault(group, f"{what} returned {arr[i]} for grasp {i} (must be >= {low})")
    return arr


def faces(group: str, out: Any, n_faces: int, what: str) -> np.ndarray:
    """An integer array of face indices in 0..n_faces-1."""
    arr = np.asarray(out)
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        if not np.issubdtype(arr.dtype, np.floating) or not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise StrategyFault(group, f"{what} returned non-integer face indices ({arr.dtype})")
    arr = arr.astype(np.int64)
    if arr.size and (arr.min() < 0 or arr.max() >= n_faces):
        bad = arr[(arr < 0) | (arr >= n_faces)].reshape(-1)[0]
        raise StrategyFault(group, f"{what} returned face {bad}, outside 0..{n_faces - 1}")
    return arr


def starts(out: Any, contacts: int, n_faces: int, allowed: np.ndarray | None) -> np.ndarray:
    """(S >= 1, m) starts: distinct faces per row, in range, on allowed faces."""
    arr = faces("initializer", np.atleast_2d(np.asarray(out)), n_faces, "the initializer")
    if arr.ndim != 2 or arr.shape[1] != contacts or not len(arr):
        raise StrategyFault("initializer", f"returned shape {arr.shape} (expected (S, {contacts}) with S >= 1)")
    s = np.sort(arr, axis=1)
    repeated = np.any(s[:, 1:] == s[:, :-1], axis=1)
    if repeated.any():
        raise StrategyFault("initializer", f"start {arr[repeated][0].tolist()} repeats a face")
    if allowed is not None and not allowed[arr].all():
        row = arr[~allowed[arr].all(axis=1)][0]
        raise StrategyFault(
            "initializer", f"start {row.tolist()} uses a face the fingertip cannot reach (see objective.allowed)"
        )
    return arr


def neighbourhoods(out: Any, grasp: np.ndarray, n_faces: int) -> list[np.ndarray]:
    """One non-empty face array per contact, in range."""
    try:
        sets = list(out)
    except TypeError:
        raise StrategyFault("neighborhood", f"returned {type(out).__name__}, not a list of face arrays") from None
    if len(sets) != len(grasp):
        raise StrategyFault("neighborhood", f"returned {len(sets)} face sets for {len(grasp)} contacts")
    checked = [faces("neighborhood", np.asarray(f).reshape(-1), n_faces, "the neighborhood") for f in sets]
    for i, f in enumerate(checked):
        if not len(f):
            raise StrategyFault("neighborhood", f"returned an empty face set for contact {i}")
    return checked
