"""Conformance checks for strategy plugins, to call from a plugin's own tests.

Like scikit-learn's ``check_estimator``: each ``check_*_plugin(obj)`` takes a strategy (an instance,
or a class built with its defaults) and raises `PluginCheckError` (an AssertionError) saying what
is wrong, or returns None. They check the group's interface (see `graspkit.registry`), batch
shapes and dtypes, determinism, independence of contact order, behaviour on degenerate grasps and
that the strategy is fast enough for the search. They run on small analytic meshes in a few
seconds::

    from graspkit.testing import check_quality_plugin
    from my_plugin import MyMetric

    def test_conforms():
        check_quality_plugin(MyMetric())
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from graspkit import hierarchy as hier
from graspkit.hierarchy import Level
from graspkit.quality import FORCE_CLOSURE_TOL
from graspkit.registry import LevelQuality, interface_problem
from graspkit.shapes import box, icosphere

#: tolerance for "the same value" between batched, single and permuted calls
TOL = 1e-9


class PluginCheckError(AssertionError):
    """A plugin does not conform; the message says which check failed and how."""


def _require(ok: Any, message: str) -> None:
    if not ok:
        raise PluginCheckError(message)


def _instance(obj: Any, group: str) -> Any:
    """Build a class with its defaults; check the result against the group's interface."""
    if isinstance(obj, type):
        obj = obj()
    problem = interface_problem(group, obj)
    _require(problem is None, f"{type(obj).__name__}: {problem}")
    return obj


def sphere_level(subdivisions: int = 2) -> Level:
    """The unit icosphere as a hierarchy level (320 faces at 2 subdivisions), centre at the origin."""
    return hier.make_level(*icosphere(subdivisions))


def random_grasps(level: Level, batch: int, contacts: int, seed: int = 0) -> np.ndarray:
    """(batch, contacts) distinct random face indices of `level`."""
    rng = np.random.default_rng(seed)
    return np.stack([rng.choice(level.n_faces, size=contacts, replace=False) for _ in range(batch)])


def equator_grasp(level: Level, contacts: int = 3) -> np.ndarray:
    """Faces nearest to `contacts` evenly spaced points of the equator: a force-closed sphere grasp."""
    t = 2 * np.pi * np.arange(contacts) / contacts
    targets = np.stack([np.cos(t), np.sin(t), np.zeros(contacts)], axis=1)
    return np.array([int(np.argmin(np.linalg.norm(level.midpoints - p, axis=1))) for p in targets])


def _values(out: Any, batch: int, what: str) -> np.ndarray:
    _require(isinstance(out, np.ndarray), f"{what} returned {type(out).__name__}, expected a numpy array")
    _require(out.shape == (batch,), f"{what} returned shape {out.shape}, expected ({batch},)")
    _require(np.issubdtype(out.dtype, np.floating), f"{what} returned dtype {out.dtype}, expected floating")
    _require(np.all(np.isfinite(out)), f"{what} returned non-finite values: {out[~np.isfinite(out)][:5]}")
    return out


def _timed(fn: Any, *args: Any) -> tuple[Any, float]:
    t0 = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t0


def check_quality_plugin(
    obj: Any, *, force_closure: bool = True, max_seconds_per_grasp: float = 0.05, batch: int = 24
) -> None:
    """Check a ``graspkit.quality`` strategy (and its ``for_level`` fast path, if it has one).

    `force_closure`: the metric is a force-closure measure, so a grasp whose normals all point
    the same way scores <= FORCE_CLOSURE_TOL and an evenly spread sphere grasp scores > 0.
    """
    q = _instance(obj, "quality")
    level, center = sphere_level(), np.zeros(3)
    grasps = random_grasps(level, batch, 3)
    pts, nrm = level.midpoints[grasps], level.normals[grasps]
    p0, n0 = pts.copy(), nrm.copy()
    values, seconds = _timed(q, pts, nrm, center)
    values = _values(values, batch, "quality(points (B, 3, 3), normals, center)")
    _require(np.array_equal(pts, p0) and np.array_equal(nrm, n0), "quality modified its input arrays")
    _require(np.allclose(q(pts, nrm, center), values, atol=TOL, rtol=0), "quality is not deterministic")
    single = np.array([float(q(pts[i : i + 1], nrm[i : i + 1], center)[0]) for i in range(batch)])
    _require(np.allclose(single, values, atol=TOL, rtol=0), "batched values differ from one-grasp calls")
    perm = [2, 0, 1]
    _require(
        np.allclose(q(pts[:, perm], nrm[:, perm], center), values, atol=TOL, rtol=0),
        "quality depends on the order of the contacts (the search caches unordered face sets)",
    )
    _require(
        seconds / batch <= max_seconds_per_grasp, f"{seconds / batch * 1e3:.1f} ms per grasp: too slow for the search"
    )
    for m in (2, 4):
        g = random_grasps(level, 4, m, 1)
        _values(q(level.midpoints[g], level.normals[g], center), 4, f"quality on {m} contacts")
    # degenerate grasps: one face three times; three coplanar contacts with the same normal
    flat = hier.make_level(*box((1.0, 1.0, 1.0), 2))
    side = np.flatnonzero(np.isclose(flat.normals[:, 2], -1.0))[:3]
    degenerate_p = np.stack([level.midpoints[[5, 5, 5]], flat.midpoints[side]])
    degenerate_n = np.stack([level.normals[[5, 5, 5]], flat.normals[side]])
    deg = _values(q(degenerate_p, degenerate_n, center), 2, "quality on degenerate grasps")
    if force_closure:
        _require(np.all(deg <= FORCE_CLOSURE_TOL), f"degenerate grasps (parallel normals) score {deg}, expected <= 0")
        good = equator_grasp(level)
        gq = float(q(level.midpoints[good][None], level.normals[good][None], center)[0])
        _require(gq > FORCE_CLOSURE_TOL, f"an evenly spread 3-contact sphere grasp scores {gq}, expected > 0")
    if hasattr(q, "for_level"):
        _check_level_quality(q, level, center, grasps, values)


def _check_level_quality(q: Any, level: Level, center: np.ndarray, grasps: np.ndarray, values: np.ndarray) -> None:
    """The fast path agrees with __call__, and its bounds are upper bounds."""
    ev = q.for_level(level.midpoints, level.normals, center)
    _require(isinstance(ev, LevelQuality), "for_level(...) must return an object with evaluate() and bound()")
    exact = _values(np.asarray(ev.evaluate(grasps)), len(grasps), "for_level(...).evaluate(faces)")
    _require(np.allclose(exact, values, atol=1e-7, rtol=0), "for_level(...).evaluate disagrees with __call__")
    # neighbours of one anchor (what the search asks for) and unrelated grasps
    anchor = grasps[0]
    neighbours = [f for f in level.adjacency[anchor[0]].indices.tolist() if f not in anchor][:8]
    near = np.array([[f, *anchor[1:]] for f in neighbours] + [anchor.tolist()])
    for rows in (grasps, near):
        want = np.asarray(ev.evaluate(rows))
        for tier in ("bound", "refine"):
            fn = getattr(ev, tier, None)
            if fn is None:
                continue
            ub = np.asarray(fn(rows, anchor), dtype=np.float64)
            _require(
                ub.shape == (len(rows),), f"{tier}(faces, anchor) returned shape {ub.shape}, expected ({len(rows)},)"
            )
            proves_zero = ub <= FORCE_CLOSURE_TOL  # the search then takes Q = 0 without evaluating
            bad = ~proves_zero & (ub < want - 1e-7)
            _require(not bad.any(), f"{tier}(faces, anchor) is below the exact value: {ub[bad][:3]} < {want[bad][:3]}")
            bad = proves_zero & (np.abs(want) > FORCE_CLOSURE_TOL)
            _require(
                not bad.any(),
                f"{tier}(faces, anchor) <= FORCE_CLOSURE_TOL claims Q = 0, but the exact values are {want[bad][:3]}",
            )


def check_reachability_plugin(obj: Any, *, max_seconds_per_grasp: float = 1e-3, batch: int = 256) -> None:
    """Check a ``graspkit.reachability`` strategy: (B, m, 3) -> (B,) finite values >= 0."""
    r = _instance(obj, "reachability")
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1, 1, size=(batch, 3, 3))
    p0 = pts.copy()
    values, seconds = _timed(r, pts)
    values = _values(values, batch, "reachability(points (B, 3, 3))")
    _require(np.array_equal(pts, p0), "reachability modified its input array")
    _require(np.all(values >= 0), "reachability returned negative values")
    _require(np.allclose(r(pts), values, atol=TOL, rtol=0), "reachability is not deterministic")
    single = np.array([float(r(pts[i : i + 1])[0]) for i in range(8)])
    _require(np.allclose(single, values[:8], atol=TOL, rtol=0), "batched values differ from one-grasp calls")
    _require(np.allclose(r(pts[:, [2, 0, 1]]), values, atol=TOL, rtol=0), "reachability depends on the contact order")
    for m in (2, 5):
        _values(r(rng.uniform(-1, 1, size=(4, m, 3))), 4, f"reachability on {m} contacts")
    same = _values(r(np.zeros((1, 3, 3)) + 0.3), 1, "reachability of three coincident contacts")
    _require(same[0] >= 0, "coincident contacts give a negative reach")
    _require(
        seconds / batch <= max_seconds_per_grasp, f"{seconds / batch * 1e6:.0f} us per grasp: too slow (vectorise)"
    )


def check_neighborhood_plugin(obj: Any, *, max_seconds_per_call: float = 0.05) -> None:
    """Check a ``graspkit.neighborhood`` strategy on an icosphere's vertex-sharing adjacency."""
    nb = _instance(obj, "neighborhood")
    level = sphere_level()
    for grasp in random_grasps(level, 4, 3, 2):
        before = grasp.copy()
        for closed in (True, False):
            sets, seconds = _timed(nb, level.adjacency, grasp, closed)
            _require(isinstance(sets, list | tuple), f"neighbourhood returned {type(sets).__name__}, expected a list")
            _require(len(sets) == len(grasp), f"neighbourhood returned {len(sets)} sets for {len(grasp)} contacts")
            for i, s in enumerate(sets):
                _require(isinstance(s, np.ndarray) and s.ndim == 1, f"set {i} is not a 1-D numpy array")
                _require(np.issubdtype(s.dtype, np.integer), f"set {i} has dtype {s.dtype}, expected integer")
                _require(len(s) and s.min() >= 0 and s.max() < level.n_faces, f"set {i} holds faces outside the level")
                _require(len(np.unique(s)) == len(s), f"set {i} repeats faces")
                _require(grasp[i] in s, f"set {i} does not contain the contact's own face {grasp[i]}")
            again = nb(level.adjacency, grasp, closed)
            _require(
                all(np.array_equal(a, b) for a, b in zip(sets, again, strict=True)),
                "neighbourhood is not deterministic",
            )
            _require(np.array_equal(grasp, before), "neighbourhood modified the grasp")
            _require(seconds <= max_seconds_per_call, f"{seconds * 1e3:.1f} ms per call: too slow")


def _objective(level: Level, allowed: np.ndarray | None = None) -> Any:
    from graspkit.quality import L1
    from graspkit.reachability import centroid_reach
    from graspkit.search import LevelObjective, level_quality

    return LevelObjective(level, level_quality(L1(), level, np.zeros(3)), centroid_reach, 0.5, 4.0, allowed=allowed)


def check_initializer_plugin(obj: Any, *, contacts: tuple[int, ...] = (3,), max_seconds: float = 30.0) -> None:
    """Check a ``graspkit.initializer`` strategy: (S, m) distinct, allowed faces, same seed same starts."""
    init = _instance(obj, "initializer")
    level = sphere_level(1)
    for m in contacts:
        starts, seconds = _timed(init, level, m, np.random.default_rng(3), _objective(level))
        starts = np.atleast_2d(np.asarray(starts))
        _require(np.issubdtype(starts.dtype, np.integer), f"starts have dtype {starts.dtype}, expected integer")
        _require(
            starts.ndim == 2 and starts.shape[1] == m and len(starts) >= 1,
            f"starts have shape {starts.shape}, expected (S, {m})",
        )
        _require(starts.min() >= 0 and starts.max() < level.n_faces, "starts use faces outside the level")
        _require(all(len(set(r)) == m for r in starts.tolist()), "a start uses one face for two contacts")
        again = np.atleast_2d(np.asarray(init(level, m, np.random.default_rng(3), _objective(level))))
        _require(np.array_equal(starts, again), "initializer is not deterministic under the same seed")
        _require(seconds <= max_seconds, f"{seconds:.1f} s for one call: too slow")
        for allowed in (level.midpoints[:, 2] > 0.2, level.midpoints[:, 2] < -0.2):  # two disjoint caps
            restricted = np.atleast_2d(np.asarray(init(level, m, np.random.default_rng(3), _objective(level, allowed))))
            _require(
                allowed[restricted].all(),
                "initializer ignores objective.allowed (see graspkit.initialize.allowed_faces)",
            )


__all__ = [
    "PluginCheckError",
    "check_initializer_plugin",
    "check_neighborhood_plugin",
    "check_quality_plugin",
    "check_reachability_plugin",
    "equator_grasp",
    "random_grasps",
    "sphere_level",
]
