"""Conformance checks for strategy plugins, in scikit-learn's ``check_estimator`` manner.

`checks(group, obj)` yields one named `Check` per property a strategy of `group` must have
(the interface, batch shapes and dtypes, determinism, independence of contact order, degenerate
grasps, the level fast path's bounds, declared options, and, where a reference exists, values:
an L1-like metric against `l1_quality` on analytic grasps). `check_plugin` runs them all and lists
every failure; `parametrize` makes each a pytest case, so a plugin's test run lists each check::

    from graspkit.testing import parametrize
    from my_plugin import MyMetric

    @parametrize("quality", MyMetric)
    def test_conforms(check):
        check()

Checks run on small analytic meshes in seconds and never time anything (no wall-clock limits
that flake on a loaded machine). They use only what `graspkit.plugin` documents.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from graspkit import hierarchy as hier
from graspkit.hierarchy import Level
from graspkit.plugin import GROUPS, LevelQuality
from graspkit.plugin.registry import declared_options, interface_problem
from graspkit.quality import FORCE_CLOSURE_TOL, l1_quality
from graspkit.settings import DEFAULTS
from graspkit.shapes import box, icosphere

#: tolerance for "the same value" between batched, single and permuted calls
TOL = 1e-9


class PluginCheckError(AssertionError):
    """A plugin does not conform; the message says which check failed and how."""


class PluginCheckSkipped(Exception):
    """A check that has nothing to test for this strategy (no reference given, no fast path, ...): says why."""


def _skip(reason: str) -> None:
    raise PluginCheckSkipped(reason)


def _require(ok: Any, message: str) -> None:
    if not ok:
        raise PluginCheckError(message)


@dataclass(frozen=True)
class Check:
    """One named property of a strategy; calling it raises `PluginCheckError` if it does not hold."""

    name: str
    run: Callable[[], None]

    def __call__(self) -> None:
        try:
            self.run()
        except PluginCheckError as exc:
            raise PluginCheckError(f"{self.name}: {exc}") from None
        except PluginCheckSkipped as exc:
            raise PluginCheckSkipped(f"{self.name}: {exc}") from None
        except Exception as exc:  # the strategy itself raised: a failure of this check, not a crash
            raise PluginCheckError(f"{self.name}: the strategy raised {type(exc).__name__}: {exc}") from exc

    def __repr__(self) -> str:
        return self.name


def _instance(obj: Any, group: str) -> Any:
    """Build a class (a factory) with its defaults; check the result against the group's interface."""
    if isinstance(obj, type):
        obj = obj(**{o.name: o.default for o in declared_options(obj)})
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


def equator_grasp(level: Level, contacts: int = DEFAULTS.contacts) -> np.ndarray:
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


def _objective(level: Level, allowed: np.ndarray | None = None) -> Any:
    from graspkit.quality import L1
    from graspkit.reachability import centroid_reach
    from graspkit.search import LevelObjective, level_quality

    return LevelObjective(level, level_quality(L1(), level, np.zeros(3)), centroid_reach, 0.5, 4.0, allowed=allowed)


# --------------------------------------------------------------------------- the generator


def checks(group: str, obj: Any, **settings: Any) -> list[Check]:
    """The named checks of a strategy (an instance, or a factory built with its defaults).

    `settings` tune what is expected: quality ``force_closure`` (default True: a grasp with
    parallel normals scores <= 0, an evenly spread sphere grasp > 0) and ``reference`` (a
    callable ``(points, normals, center) -> (B,)``, or "l1": `l1_quality` with the metric's
    ``mu``/``edges``; the metric must agree with it on analytic grasps); initializer
    ``contacts`` (tuple of m to try, default (3,)).
    """
    if group not in GROUPS:
        raise KeyError(f"unknown group {group!r}; groups: {', '.join(GROUPS)}")
    built: list[Any] = []

    def instance() -> Any:
        if not built:
            built.append(_instance(obj, group))
        return built[0]

    def bind(fn: Callable[..., None]) -> Callable[[], None]:
        accepted = inspect.signature(fn).parameters
        return lambda: fn(instance(), **{k: v for k, v in settings.items() if k in accepted})

    out = [Check(f"{group}:interface", lambda: instance() and None)]
    if isinstance(obj, type) or declared_options(type(obj)) or getattr(obj, "options", None) is not None:
        out.append(Check(f"{group}:declared_options", lambda: _declared_options(obj)))
    for name, fn in _CHECKS[group]:
        out.append(Check(f"{group}:{name}", bind(fn)))
    return out


def check_plugin(group: str, obj: Any, **settings: Any) -> dict[str, str]:
    """Run every check of `checks`: ``{name: "passed" or "skipped: why"}``, or one `PluginCheckError`
    listing every check that failed."""
    failures, report = [], {}
    for check in checks(group, obj, **settings):
        try:
            check()
            report[check.name] = "passed"
        except PluginCheckError as exc:
            failures.append(str(exc))
            report[check.name] = "failed"
        except PluginCheckSkipped as exc:
            report[check.name] = "skipped: " + str(exc).removeprefix(f"{check.name}: ")
    if failures:
        raise PluginCheckError(f"{len(failures)} check(s) failed:\n  " + "\n  ".join(failures))
    return report


@dataclass(frozen=True)
class _PytestCheck:
    """A check as a pytest case: a skipped check is reported as skipped, with its reason."""

    check: Check

    def __call__(self) -> None:
        import pytest

        try:
            self.check()
        except PluginCheckSkipped as exc:
            pytest.skip(str(exc))

    def __repr__(self) -> str:
        return self.check.name


def parametrize(group: str, obj: Any, **settings: Any) -> Any:
    """``pytest.mark.parametrize("check", checks(group, obj), ids=names)``: one test per check
    (checks with nothing to test are skipped, saying why)."""
    import pytest

    found = checks(group, obj, **settings)
    return pytest.mark.parametrize("check", [_PytestCheck(c) for c in found], ids=[c.name for c in found])


def _declared_options(obj: Any) -> None:
    """Options are declared as the loader reads them, their defaults parse as their own type, and
    the factory builds with them (what `graspkit plugins` and ``--opt`` rely on)."""
    factory = obj if isinstance(obj, type) else type(obj)
    try:
        declared = declared_options(factory)
    except TypeError as exc:
        raise PluginCheckError(str(exc)) from None
    names = [o.name for o in declared]
    _require(len(set(names)) == len(names), f"options declared twice: {names}")
    for o in declared:
        _require(
            o.type in (int, float, str, bool), f"option {o.name!r} has type {o.type!r}; use int, float, str or bool"
        )
        if o.default is not None:
            try:
                back = o.parse(str(o.default).lower() if o.type is bool else str(o.default))
            except ValueError as exc:
                raise PluginCheckError(f"option {o.name!r}: its default does not parse: {exc}") from None
            _require(back == o.default, f"option {o.name!r}: default {o.default!r} parses back as {back!r}")
    if isinstance(obj, type):
        try:
            obj(**{o.name: o.default for o in declared})
        except Exception as exc:
            raise PluginCheckError(
                f"raises when built with its declared defaults: {type(exc).__name__}: {exc}"
            ) from None


# --------------------------------------------------------------------------- quality


def _quality_data() -> tuple[Level, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    level = sphere_level()
    grasps = random_grasps(level, 24, 3)
    return level, np.zeros(3), grasps, level.midpoints[grasps], level.normals[grasps]


def _q_shape(q: Any) -> None:
    level, center, grasps, pts, nrm = _quality_data()
    _values(q(pts, nrm, center), len(grasps), "quality(points (B, 3, 3), normals, center)")


def _q_inputs_untouched(q: Any) -> None:
    _, center, _, pts, nrm = _quality_data()
    p0, n0, c0 = pts.copy(), nrm.copy(), center.copy()
    q(pts, nrm, center)
    _require(np.array_equal(pts, p0) and np.array_equal(nrm, n0) and np.array_equal(center, c0),
             "quality modified its input arrays")  # fmt: skip


def _q_deterministic(q: Any) -> None:
    _, center, _, pts, nrm = _quality_data()
    _require(np.allclose(q(pts, nrm, center), q(pts, nrm, center), atol=TOL, rtol=0), "quality is not deterministic")


def _q_batched(q: Any) -> None:
    _, center, grasps, pts, nrm = _quality_data()
    values = np.asarray(q(pts, nrm, center))
    single = np.array([float(q(pts[i : i + 1], nrm[i : i + 1], center)[0]) for i in range(len(grasps))])
    _require(np.allclose(single, values, atol=TOL, rtol=0), "batched values differ from one-grasp calls")


def _q_order(q: Any) -> None:
    _, center, _, pts, nrm = _quality_data()
    perm = [2, 0, 1]
    _require(
        np.allclose(q(pts[:, perm], nrm[:, perm], center), q(pts, nrm, center), atol=TOL, rtol=0),
        "quality depends on the order of the contacts (the search caches unordered face sets)",
    )


def _q_contact_counts(q: Any) -> None:
    level = sphere_level()
    for m in (2, 4):
        g = random_grasps(level, 4, m, 1)
        _values(q(level.midpoints[g], level.normals[g], np.zeros(3)), 4, f"quality on {m} contacts")


def _degenerate() -> tuple[np.ndarray, np.ndarray]:
    """One face three times; three coplanar contacts with the same normal (no force closure)."""
    level = sphere_level()
    flat = hier.make_level(*box((1.0, 1.0, 1.0), 2))
    side = np.flatnonzero(np.isclose(flat.normals[:, 2], -1.0))[:3]
    return (np.stack([level.midpoints[[5, 5, 5]], flat.midpoints[side]]),
            np.stack([level.normals[[5, 5, 5]], flat.normals[side]]))  # fmt: skip


def _q_degenerate(q: Any, force_closure: bool = True) -> None:
    p, n = _degenerate()
    deg = _values(q(p, n, np.zeros(3)), 2, "quality on degenerate grasps")
    if force_closure:
        _require(np.all(deg <= FORCE_CLOSURE_TOL), f"degenerate grasps (parallel normals) score {deg}, expected <= 0")


def _q_spread(q: Any, force_closure: bool = True) -> None:
    if not force_closure:
        _skip("force_closure=False: the metric is not expected to tell force closure")
    level = sphere_level()
    good = equator_grasp(level)
    gq = float(q(level.midpoints[good][None], level.normals[good][None], np.zeros(3))[0])
    _require(gq > FORCE_CLOSURE_TOL, f"an evenly spread 3-contact sphere grasp scores {gq}, expected > 0")


def analytic_grasps() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grasps on the unit sphere whose geometry is known exactly: (points (4, 3, 3), their inward
    normals, points (4, 4, 3)); the four-contact sets are an equator triple plus a repeat, a
    regular tetrahedron, a square on the equator and a tilted square; inward normals are -points."""
    t3 = 2 * np.pi * np.arange(3) / 3
    equator3 = np.stack([np.cos(t3), np.sin(t3), np.zeros(3)], axis=1)
    tetra = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=np.float64) / np.sqrt(3)
    square = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], dtype=np.float64)
    tilted = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, 0, 1]], dtype=np.float64)
    pts = np.stack([np.vstack([equator3, equator3[:1]]), tetra, square, tilted])
    return pts[:, :3], -pts[:, :3], pts  # 3-contact sets, their normals, and the 4-contact sets


def _q_reference(q: Any, reference: Any = None) -> None:
    """Values equal a reference metric on analytic grasps (e.g. an L1-like metric and l1_quality)."""
    if reference is None:
        _skip("no reference given (reference='l1' or a callable compares values)")
    if reference == "l1":
        mu, edges = float(getattr(q, "mu", DEFAULTS.mu)), int(getattr(q, "edges", DEFAULTS.cone_edges))

        def reference(p: np.ndarray, n: np.ndarray, c: np.ndarray) -> np.ndarray:
            return np.array([float(np.ravel(l1_quality(p[i], n[i], c, mu, edges))[0]) for i in range(len(p))])

    p3, n3, p4 = analytic_grasps()
    for p, n in ((p3, n3), (p4, -p4)):
        got = _values(np.asarray(q(p, n, np.zeros(3))), len(p), "quality on analytic grasps")
        want = np.asarray(reference(p, n, np.zeros(3)), dtype=np.float64)
        _require(np.allclose(got, want, atol=1e-7, rtol=1e-6), f"quality {got} differs from the reference {want}")


def _q_level(q: Any) -> None:
    """The fast path (``for_level``) agrees with __call__, and its bounds are upper bounds."""
    if not hasattr(q, "for_level"):
        _skip("no for_level fast path (the search evaluates every candidate through __call__, much slower)")
    level, center, grasps, pts, nrm = _quality_data()
    values = np.asarray(q(pts, nrm, center))
    ev = q.for_level(level.midpoints, level.normals, center)
    _require(isinstance(ev, LevelQuality), "for_level(...) must return an object with evaluate() and bound()")
    exact = _values(np.asarray(ev.evaluate(grasps)), len(grasps), "for_level(...).evaluate(faces)")
    _require(np.allclose(exact, values, atol=1e-7, rtol=0), "for_level(...).evaluate disagrees with __call__")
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
            _require(not bad.any(),
                     f"{tier}(faces, anchor) <= FORCE_CLOSURE_TOL claims Q = 0, but the exact values are {want[bad][:3]}")  # fmt: skip


def _force_closed_sample(mu: float = DEFAULTS.mu) -> tuple[np.ndarray, np.ndarray]:
    """3-contact grasps on the unit sphere that are force-closed by l1_quality at `mu`: (points, normals)."""
    level = sphere_level()
    grasps = random_grasps(level, 64, 3, 7)
    pts, nrm = level.midpoints[grasps], level.normals[grasps]
    p3, n3, _ = analytic_grasps()
    pts, nrm = np.concatenate([p3, pts]), np.concatenate([n3, nrm])
    ref = np.array(
        [float(np.ravel(l1_quality(pts[i], nrm[i], np.zeros(3), mu, DEFAULTS.cone_edges))[0]) for i in range(len(pts))]
    )
    keep = ref > 1e-6
    return pts[keep], nrm[keep]


def _q_force_closed_non_negative(q: Any, force_closure: bool = True) -> None:
    """A force-closed grasp is never scored below zero (zero means 'no force closure')."""
    if not force_closure:
        _skip("force_closure=False: the metric is not expected to tell force closure")
    pts, nrm = _force_closed_sample(float(getattr(q, "mu", 1.0)))
    values = _values(np.asarray(q(pts, nrm, np.zeros(3))), len(pts), "quality on force-closed grasps")
    bad = values < -FORCE_CLOSURE_TOL
    _require(not bad.any(), f"force-closed grasps score below zero: {values[bad][:3]} (e.g. the equator triple)")


def _q_half_space_zero(q: Any, force_closure: bool = True) -> None:
    """Grasps whose normals all lie in one half-space (contacts near one pole) cannot be force-closed: Q <= 0."""
    if not force_closure:
        _skip("force_closure=False: the metric is not expected to tell force closure")
    rng = np.random.default_rng(11)
    ang = rng.uniform(0, 2 * np.pi, size=(16, 3))
    tilt = rng.uniform(0.02, 0.2, size=(16, 3))  # within ~11 degrees of the pole: normals within 11 degrees of -z
    pts = np.stack([np.sin(tilt) * np.cos(ang), np.sin(tilt) * np.sin(ang), np.cos(tilt)], axis=2)
    mu = float(getattr(q, "mu", 1.0))
    if np.degrees(np.arctan(mu)) + 12.0 >= 90.0:
        _skip(
            f"mu {mu}: friction cones this wide reach past the half-space, so no grasp near one pole is known unclosed"
        )
    values = _values(np.asarray(q(pts, -pts, np.zeros(3))), len(pts), "quality on one-sided grasps")
    bad = values > FORCE_CLOSURE_TOL
    _require(not bad.any(), f"grasps with every normal in one half-space score {values[bad][:3]}, expected <= 0")


def _rebuilt(q: Any, **changes: Any) -> Any:
    """The metric's class built with its declared defaults, its current option values and `changes`."""
    factory = type(q)
    values = {o.name: getattr(q, o.name, o.default) for o in declared_options(factory)}
    return factory(**{**values, **changes})


def _q_mu_monotone(q: Any, force_closure: bool = True) -> None:
    """More friction never lowers Q, and a metric that tells force closure and declares ``mu`` responds to it."""
    if "mu" not in {o.name for o in declared_options(type(q))}:
        _skip("the metric declares no mu option (--mu does not reach it)")
    level = sphere_level()
    grasps = random_grasps(level, 64, 3, 13)
    p3, n3, _ = analytic_grasps()
    pts = np.concatenate([p3, level.midpoints[grasps]])
    nrm = np.concatenate([n3, level.normals[grasps]])
    rows = [_values(np.asarray(_rebuilt(q, mu=mu)(pts, nrm, np.zeros(3))), len(pts), f"quality at mu {mu}")
            for mu in (0.25, 0.5, 1.0)]  # fmt: skip
    for lo, hi, (a, b) in ((rows[0], rows[1], (0.25, 0.5)), (rows[1], rows[2], (0.5, 1.0))):
        bad = hi < lo - 1e-9 * np.maximum(1.0, np.abs(lo))
        _require(not bad.any(), f"Q falls when mu rises from {a} to {b}: {lo[bad][:3]} -> {hi[bad][:3]}")
    if force_closure:  # wider cones close more grasps: a force-closure metric must see it somewhere
        _require(
            np.any(rows[2] > rows[0] + 1e-6), "Q is the same at mu 0.25 and 1 on every grasp: the metric ignores mu"
        )


def _q_translation_invariant(q: Any) -> None:
    """Moving the contacts and the centre together changes nothing (Q depends on the arms p - c only)."""
    _, center, _, pts, nrm = _quality_data()
    shift = np.array([0.7, -1.3, 2.1])
    a = np.asarray(q(pts, nrm, center))
    b = _values(np.asarray(q(pts + shift, nrm, center + shift)), len(pts), "quality on moved grasps")
    _require(
        np.allclose(a, b, atol=1e-7, rtol=1e-6),
        f"Q changes when the grasp and the centre move together: {a[:3]} -> {b[:3]}",
    )


def _q_depends_on_centre(q: Any) -> None:
    """Moving only the centre (the torque origin) changes Q of some grasp: the metric uses the centre."""
    pts, nrm = _force_closed_sample(float(getattr(q, "mu", 1.0)))
    a = np.asarray(q(pts, nrm, np.zeros(3)))
    b = _values(np.asarray(q(pts, nrm, np.array([0.35, -0.25, 0.15]))), len(pts), "quality about another centre")
    _require(
        np.any(np.abs(a - b) > 1e-6), "Q is the same for every grasp when only the centre moves: the centre is ignored"
    )


# --------------------------------------------------------------------------- reachability


def _r_points() -> np.ndarray:
    return np.random.default_rng(0).uniform(-1, 1, size=(64, 3, 3))


def _r_shape(r: Any) -> None:
    _values(r(_r_points()), 64, "reachability(points (B, 3, 3))")


def _r_inputs_untouched(r: Any) -> None:
    pts = _r_points()
    r(pts)
    _require(np.array_equal(pts, _r_points()), "reachability modified its input array")


def _r_non_negative(r: Any) -> None:
    _require(np.all(np.asarray(r(_r_points())) >= 0), "reachability returned negative values")
    same = _values(r(np.zeros((1, 3, 3)) + 0.3), 1, "reachability of three coincident contacts")
    _require(same[0] >= 0, "coincident contacts give a negative reach")


def _r_deterministic(r: Any) -> None:
    pts = _r_points()
    _require(np.allclose(r(pts), r(pts), atol=TOL, rtol=0), "reachability is not deterministic")


def _r_batched(r: Any) -> None:
    pts = _r_points()
    values = np.asarray(r(pts))
    single = np.array([float(r(pts[i : i + 1])[0]) for i in range(8)])
    _require(np.allclose(single, values[:8], atol=TOL, rtol=0), "batched values differ from one-grasp calls")


def _r_order(r: Any) -> None:
    pts = _r_points()
    _require(np.allclose(r(pts[:, [2, 0, 1]]), r(pts), atol=TOL, rtol=0), "reachability depends on the contact order")


def _r_contact_counts(r: Any) -> None:
    rng = np.random.default_rng(1)
    for m in (2, 5):
        _values(r(rng.uniform(-1, 1, size=(4, m, 3))), 4, f"reachability on {m} contacts")


# --------------------------------------------------------------------------- neighbourhood


def _nb_cases() -> Iterator[tuple[Level, np.ndarray, bool]]:
    level = sphere_level()
    for grasp in random_grasps(level, 4, 3, 2):
        for closed in (True, False):
            yield level, grasp, closed


def _nb_sets(nb: Any) -> None:
    for level, grasp, closed in _nb_cases():
        sets = nb(level.adjacency, grasp, closed)
        _require(isinstance(sets, list | tuple), f"neighbourhood returned {type(sets).__name__}, expected a list")
        _require(len(sets) == len(grasp), f"neighbourhood returned {len(sets)} sets for {len(grasp)} contacts")
        for i, s in enumerate(sets):
            _require(isinstance(s, np.ndarray) and s.ndim == 1, f"set {i} is not a 1-D numpy array")
            _require(np.issubdtype(s.dtype, np.integer), f"set {i} has dtype {s.dtype}, expected integer")
            _require(len(s) and s.min() >= 0 and s.max() < level.n_faces, f"set {i} holds faces outside the level")
            _require(len(np.unique(s)) == len(s), f"set {i} repeats faces")


def _nb_own_face(nb: Any) -> None:
    for level, grasp, closed in _nb_cases():
        for i, s in enumerate(nb(level.adjacency, grasp, closed)):
            _require(grasp[i] in np.asarray(s), f"set {i} does not contain the contact's own face {grasp[i]}")


def _nb_deterministic(nb: Any) -> None:
    for level, grasp, closed in _nb_cases():
        a, b = nb(level.adjacency, grasp, closed), nb(level.adjacency, grasp, closed)
        _require(all(np.array_equal(x, y) for x, y in zip(a, b, strict=True)), "neighbourhood is not deterministic")


def _nb_grasp_untouched(nb: Any) -> None:
    for level, grasp, closed in _nb_cases():
        before = grasp.copy()
        nb(level.adjacency, grasp, closed)
        _require(np.array_equal(grasp, before), "neighbourhood modified the grasp")


# --------------------------------------------------------------------------- initializer


def _starts(init: Any, m: int, allowed: np.ndarray | None = None) -> np.ndarray:
    level = sphere_level(1)
    return np.atleast_2d(np.asarray(init(level, m, np.random.default_rng(3), _objective(level, allowed))))


def _i_shape(init: Any, contacts: tuple[int, ...] = (3,)) -> None:
    n = sphere_level(1).n_faces
    for m in contacts:
        starts = _starts(init, m)
        _require(np.issubdtype(starts.dtype, np.integer), f"starts have dtype {starts.dtype}, expected integer")
        _require(starts.ndim == 2 and starts.shape[1] == m and len(starts) >= 1,
                 f"starts have shape {starts.shape}, expected (S, {m})")  # fmt: skip
        _require(starts.min() >= 0 and starts.max() < n, "starts use faces outside the level")


def _i_distinct(init: Any, contacts: tuple[int, ...] = (3,)) -> None:
    for m in contacts:
        _require(all(len(set(r)) == m for r in _starts(init, m).tolist()), "a start uses one face for two contacts")


def _i_deterministic(init: Any, contacts: tuple[int, ...] = (3,)) -> None:
    for m in contacts:
        _require(
            np.array_equal(_starts(init, m), _starts(init, m)), "initializer is not deterministic under the same seed"
        )


def _i_allowed(init: Any, contacts: tuple[int, ...] = (3,)) -> None:
    level = sphere_level(1)
    for m in contacts:
        for allowed in (level.midpoints[:, 2] > 0.2, level.midpoints[:, 2] < -0.2):  # two disjoint caps
            _require(allowed[_starts(init, m, allowed)].all(),
                     "initializer ignores objective.allowed (see graspkit.initialize.allowed_faces)")  # fmt: skip


# --------------------------------------------------------------------------- renderer


def _render_scene() -> tuple[Any, Any]:
    from graspkit import render

    scene = render.Scene()
    scene.add(render.sphere(np.zeros(3), 0.5, (0.8, 0.1, 0.1)))
    camera = render.Camera(eye=np.array([0.0, -3.0, 0.0]), target=np.zeros(3), up=np.array([0.0, 0.0, 1.0]),
                           fov=30.0, width=96, height=64)  # fmt: skip
    return scene, camera


def _v_image(renderer: Any) -> None:
    scene, camera = _render_scene()
    img = renderer.render(scene, camera)
    _require(isinstance(img, np.ndarray), f"render returned {type(img).__name__}, expected a numpy array")
    _require(img.shape == (camera.height, camera.width, 3), f"image shape {img.shape}, expected (64, 96, 3)")
    _require(img.dtype == np.uint8, f"image dtype {img.dtype}, expected uint8")


def _v_draws(renderer: Any) -> None:
    scene, camera = _render_scene()
    img = np.asarray(renderer.render(scene, camera), dtype=np.int64)
    centre, corner = img[camera.height // 2, camera.width // 2], img[1, 1]
    _require(corner.min() >= 200, f"the background corner is {corner.tolist()}, expected near white")
    _require(centre[0] > centre[1] + 30, f"the red sphere's centre pixel is {centre.tolist()}, expected red")


_CHECKS: dict[str, list[tuple[str, Callable[..., None]]]] = {
    "quality": [("batch_shape", _q_shape), ("inputs_untouched", _q_inputs_untouched),
                ("deterministic", _q_deterministic), ("batched_equals_single", _q_batched),
                ("contact_order_invariant", _q_order), ("any_contact_count", _q_contact_counts),
                ("degenerate_not_force_closed", _q_degenerate), ("spread_grasp_force_closed", _q_spread),
                ("force_closed_non_negative", _q_force_closed_non_negative),
                ("half_space_not_force_closed", _q_half_space_zero), ("non_decreasing_in_mu", _q_mu_monotone),
                ("translation_invariant", _q_translation_invariant), ("depends_on_centre", _q_depends_on_centre),
                ("matches_reference", _q_reference), ("level_fast_path", _q_level)],
    "reachability": [("batch_shape", _r_shape), ("inputs_untouched", _r_inputs_untouched),
                     ("non_negative", _r_non_negative), ("deterministic", _r_deterministic),
                     ("batched_equals_single", _r_batched), ("contact_order_invariant", _r_order),
                     ("any_contact_count", _r_contact_counts)],
    "neighborhood": [("valid_sets", _nb_sets), ("contains_own_face", _nb_own_face),
                     ("deterministic", _nb_deterministic), ("grasp_untouched", _nb_grasp_untouched)],
    "initializer": [("shape", _i_shape), ("distinct_faces", _i_distinct), ("deterministic", _i_deterministic),
                    ("honours_allowed", _i_allowed)],
    "renderer": [("image_shape", _v_image), ("draws_the_scene", _v_draws)],
}  # fmt: skip


def check_quality_plugin(obj: Any, *, force_closure: bool = True, reference: Any = None) -> None:
    """All quality checks (see `checks`)."""
    check_plugin("quality", obj, force_closure=force_closure, reference=reference)


def check_reachability_plugin(obj: Any) -> None:
    """All reachability checks: (B, m, 3) -> (B,) finite values >= 0, batched, order-free."""
    check_plugin("reachability", obj)


def check_neighborhood_plugin(obj: Any) -> None:
    """All neighbourhood checks, on an icosphere's vertex-sharing adjacency."""
    check_plugin("neighborhood", obj)


def check_initializer_plugin(obj: Any, *, contacts: tuple[int, ...] = (3,)) -> None:
    """All initialiser checks: (S, m) distinct, allowed faces, same seed same starts."""
    check_plugin("initializer", obj, contacts=contacts)


def check_renderer_plugin(obj: Any) -> None:
    """All renderer checks (renders a red sphere in this process)."""
    check_plugin("renderer", obj)


__all__ = [
    "Check",
    "PluginCheckError",
    "PluginCheckSkipped",
    "analytic_grasps",
    "check_initializer_plugin",
    "check_neighborhood_plugin",
    "check_plugin",
    "check_quality_plugin",
    "check_reachability_plugin",
    "check_renderer_plugin",
    "checks",
    "equator_grasp",
    "parametrize",
    "random_grasps",
    "sphere_level",
]
