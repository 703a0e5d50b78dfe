"""Q_mu against hand-derived facts and an independent brute-force hull."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import brute_force_facets, brute_force_quality

from graspkit.bounds import (
    cone_facet_capacity,
    cone_facets,
    facet_descent,
    gathered_support_bound,
    transferred_facet_bounds,
)
from graspkit.quality import (
    FORCE_CLOSURE_TOL,
    L1,
    cone_hull,
    convex_hull,
    hull_arrays,
    hull_facets,
    hull_quality,
    l1_quality,
    primitive_wrenches,
    tangents,
)


def equator(m: int, phase: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    t = phase + 2 * np.pi * np.arange(m) / m
    p = np.stack([np.cos(t), np.sin(t), np.zeros(m)], axis=1)
    return p, -p


def test_tangents_are_orthonormal_and_deterministic():
    rng = np.random.default_rng(0)
    n = rng.normal(size=(200, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    a, b = tangents(n)
    for x, y in [(a, b), (a, n), (b, n)]:
        assert np.allclose(np.einsum("ij,ij->i", x, y), 0, atol=1e-12)
    assert np.allclose(np.linalg.norm(a, axis=1), 1) and np.allclose(np.linalg.norm(b, axis=1), 1)
    # right-handed frame (a, b, n) and the documented rule for an axis-aligned normal
    assert np.allclose(np.cross(a, b), n)
    a0, b0 = tangents(np.array([[0.0, 0.0, 1.0]]))
    # n = z: least aligned axis x, a = z x x = y, b = z x y = -x
    assert np.allclose(a0, [[0.0, 1.0, 0.0]]) and np.allclose(b0, [[-1.0, 0.0, 0.0]])
    a2, _ = tangents(n)
    assert np.array_equal(a, a2)


def test_primitive_wrenches_by_hand():
    # contact at (1,0,0) pushing in -x, z = 0, mu = 1, k = 4: a = n x e_y... computed by hand
    p, n = np.array([1.0, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0])
    w = primitive_wrenches(p, n, np.zeros(3), mu=1.0, edges=4)
    a, b = tangents(n[None])
    for j, t in enumerate(2 * np.pi * np.arange(4) / 4):
        f = n + np.cos(t) * a[0] + np.sin(t) * b[0]
        assert np.allclose(w[j, :3], f)
        assert np.allclose(w[j, 3:], np.cross(p, f))
    # the normal component of every primitive force is 1 and the tangential one is mu
    assert np.allclose(w[:, :3] @ n, 1.0)
    assert np.allclose(np.linalg.norm(w[:, :3] - n, axis=1), 1.0)


def test_three_contacts_on_equator_are_force_closed_with_the_right_value():
    p, n = equator(3)
    q = l1_quality(p[None], n[None], np.zeros(3))[0]
    ref = brute_force_quality(primitive_wrenches(p, n, np.zeros(3)))
    assert q > 0.05
    assert q == pytest.approx(ref, rel=1e-6)


def test_antipodal_point_contacts_are_not_force_closed():
    # two antipodal contacts cannot resist torque about their axis: the wrenches span 5 dimensions
    p = np.array([[1.0, 0, 0], [-1.0, 0, 0]])
    assert l1_quality(p[None], -p[None], np.zeros(3))[0] == 0.0
    assert brute_force_quality(primitive_wrenches(p, -p, np.zeros(3))) == 0.0


def test_contacts_on_one_side_are_not_force_closed():
    p = np.array([[1.0, 0, 0], [0.9, 0.43589, 0], [0.9, -0.43589, 0]])
    assert l1_quality(p[None], -p[None], np.zeros(3))[0] == 0.0


@pytest.mark.slow
def test_box_grasps_match_brute_force():
    # contacts on faces of the box [-1,1] x [-0.5,0.5] x [-0.3,0.3], inward normals
    center = np.zeros(3)
    grasps = [
        (np.array([[1, 0.1, 0], [-1, -0.2, 0.1], [0.3, 0.5, 0]]), np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0]])),
        (np.array([[0.2, 0.5, 0], [-0.4, -0.5, 0.1], [0, 0, 0.3]]), np.array([[0, -1, 0], [0, 1, 0], [0, 0, -1]])),
        (
            np.array([[1, 0, 0], [-1, 0, 0], [0, 0.5, 0], [0, -0.5, 0]]),
            np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0]]),
        ),
    ]
    for p, n in grasps:
        p, n = p.astype(float), n.astype(float)
        q = l1_quality(p[None], n[None], center)[0]
        ref = brute_force_quality(primitive_wrenches(p, n, center))
        assert q == pytest.approx(ref, rel=1e-6, abs=1e-9)
    # the first two are typical force-closed grasps, not the silent zero of a broken hull wrapper
    assert l1_quality(grasps[0][0][None].astype(float), grasps[0][1][None].astype(float), center)[0] > 0.01


def test_random_sphere_grasps_match_brute_force_and_are_mostly_force_closed():
    rng = np.random.default_rng(3)
    p = rng.normal(size=(12, 3, 3))
    p /= np.linalg.norm(p, axis=2, keepdims=True)
    q = l1_quality(p, -p, np.zeros(3))
    ref = np.array([brute_force_quality(primitive_wrenches(g, -g, np.zeros(3))) for g in p[:6]])
    assert np.allclose(q[:6], ref, rtol=1e-6, atol=1e-9)
    assert (q > 0).sum() >= 3


def test_batched_shapes_and_contact_order_invariance():
    rng = np.random.default_rng(1)
    p = rng.normal(size=(20, 4, 3))
    p /= np.linalg.norm(p, axis=2, keepdims=True)
    q = l1_quality(p, -p, np.zeros(3))
    assert q.shape == (20,) and q.dtype == np.float64
    perm = rng.permutation(4)
    assert np.allclose(l1_quality(p[:, perm], -p[:, perm], np.zeros(3)), q, atol=1e-9)
    single = l1_quality(p[0], -p[0], np.zeros(3))
    assert single.shape == (1,) and single[0] == pytest.approx(q[0])
    with pytest.raises(ValueError):
        l1_quality(p[:, :, :2], p[:, :, :2], np.zeros(3))


def test_more_friction_never_lowers_quality_and_zero_friction_is_not_force_closed():
    p, n = equator(3, 0.3)
    qs = [l1_quality(p[None], n[None], np.zeros(3), mu=mu)[0] for mu in (0.0, 0.3, 0.6, 1.0)]
    assert qs[0] == 0.0
    assert all(b >= a - 1e-12 for a, b in zip(qs, qs[1:], strict=False))


def test_flat_or_degenerate_hulls_are_zero_not_errors():
    same = np.zeros((10, 6))
    assert hull_quality(same) == 0.0
    flat = np.hstack([np.random.default_rng(0).normal(size=(24, 5)), np.zeros((24, 1))])
    assert hull_quality(flat) == 0.0
    assert FORCE_CLOSURE_TOL < 1e-6


def test_level_evaluator_agrees_with_batched_function_and_bounds_hold():
    rng = np.random.default_rng(5)
    pts = rng.normal(size=(30, 3))
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    metric = L1()
    lvl = metric.for_level(pts, -pts, np.zeros(3))
    faces = np.array([rng.choice(30, 3, replace=False) for _ in range(40)])
    exact = lvl.evaluate(faces)
    assert np.allclose(exact, metric(pts[faces], -pts[faces], np.zeros(3)), atol=1e-9)
    bound = lvl.bound(faces, faces[0])
    assert np.all(np.maximum(bound, 0.0) >= exact - 1e-9)
    assert np.all(exact[bound <= 0] == 0.0)


def test_separation_certificates_are_sound_and_find_most_non_force_closed_grasps():
    from graspkit.bounds import separated

    rng = np.random.default_rng(11)
    p = rng.normal(size=(300, 3, 3))
    p /= np.linalg.norm(p, axis=2, keepdims=True)
    n = -p + 0.6 * rng.normal(size=p.shape)
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    sets = primitive_wrenches(p, n, np.zeros(3)).reshape(300, -1, 6)
    sep = separated(np.ascontiguousarray(sets), FORCE_CLOSURE_TOL)
    exact = np.array([hull_quality(s) for s in sets])
    assert np.all(exact[sep] == 0.0)  # a certificate never lies
    assert sep.sum() >= 0.6 * (exact == 0).sum()  # and it catches most of them (70% here)
    assert np.array_equal(l1_quality(p, n, np.zeros(3)), exact)


def _sphere_level(n: int = 60, seed: int = 3):
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(n, 3))
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    return L1().for_level(pts, -pts, np.zeros(3)), rng


def test_every_transferred_facet_part_is_a_valid_bound():
    """Valid: >= Q, and <= 0 only where Q = 0 (not force-closed), with and without descents."""
    lvl, rng = _sphere_level()
    anchor = np.array([0, 1, 2])
    while lvl.evaluate(anchor[None])[0] == 0.0:
        anchor = rng.choice(60, 3, replace=False)
    rows = np.array([rng.choice(60, 3, replace=False) for _ in range(200)])
    exact = lvl.evaluate(rows)
    descending = {part: lvl.refine(rows, anchor, part=part) for part in ("all", "first", "rest")}
    lvl.descend_parts = ()
    walking = {part: lvl.refine(rows, anchor, part=part) for part in ("all", "first", "rest")}
    for part in ("all", "first", "rest"):
        for bound in (descending[part], walking[part]):
            assert np.all(np.maximum(bound, 0.0) >= exact - 1e-9), part
        assert np.all(descending[part] <= walking[part] + 1e-12), part  # a descent only lowers a walk
    # the walk of all facets is the tightest walk, and stopping at `decide` never goes below it
    full = lvl.refine(rows, anchor)
    assert np.all(full <= np.minimum(walking["first"], walking["rest"]))
    stopped = lvl.refine(rows, anchor, decide=exact + 0.05)
    assert np.all(stopped >= full - 1e-12) and np.all(np.maximum(stopped, 0.0) >= exact - 1e-9)
    # a descent from the batch pass's few facets finds many more grasps' exact Q than the walk
    closed = exact > 0
    hits = {
        k: (np.abs(b["first"][closed] - exact[closed]) < 1e-8).mean() for k, b in (("d", descending), ("w", walking))
    }
    assert hits["d"] > 0.3 and hits["d"] > 2 * hits["w"], hits


def _descent(points: np.ndarray, start: np.ndarray, decide: float = -np.inf, steps: int = 32) -> float:
    pts = np.ascontiguousarray(points, dtype=np.float64)
    work, lines = np.empty((len(pts) + 15, 6)), np.empty((2, len(pts)))
    return facet_descent(pts, np.asarray(start, dtype=np.float64), float(decide), steps, work, lines)


def test_facet_descent_reaches_the_nearest_facet_of_polytopes_known_by_hand():
    # cross-polytope {+-e_c}: 64 simplicial facets x . s = 1 (s a sign vector), offset 1/sqrt(6);
    # from a vertex direction e_0 (support 1) the descent must reach one of them
    cross = np.concatenate([np.eye(6), -np.eye(6)])
    assert _descent(cross, np.eye(6)[0]) == pytest.approx(1 / np.sqrt(6), abs=1e-12)
    # the box prod [-c, c], c = 1..6 (every facet holds 32 corners: degenerate pivots): facets
    # x_c = +-c; from e_5 the first vertex is the facet x_5 = 6, the pivots must reach x_0 = +-1
    box = np.array(np.meshgrid(*[[-1.0, 1.0]] * 6, indexing="ij")).reshape(6, -1).T * np.arange(1, 7.0)
    assert _descent(box, np.eye(6)[5], steps=0) == pytest.approx(6.0, abs=1e-12)
    assert _descent(box, np.eye(6)[5]) == pytest.approx(1.0, abs=1e-12)
    # every point with x_0 >= 0.5: the origin is outside, an unbounded polar edge proves Q = 0
    rng = np.random.default_rng(4)
    outside = rng.normal(size=(24, 6))
    outside[:, 0] = np.abs(outside[:, 0]) + 0.5
    for _ in range(20):
        assert _descent(outside, rng.normal(size=6)) <= FORCE_CLOSURE_TOL
    # `decide`: stops once below it, still a valid bound
    early = _descent(box, np.eye(6)[5], decide=5.5)
    assert 1.0 - 1e-12 <= early < 5.5


def test_facet_descent_bounds_random_wrench_sets_and_mostly_finds_their_q():
    """Against the independent brute-force hull: never below Q, and Q itself from a start near
    the nearest facet (as a transferred facet is), far more often than that start's own value."""
    rng = np.random.default_rng(5)
    hits, start_hits, closed = 0, 0, 0
    for _ in range(60):
        p = rng.normal(size=(3, 3))
        p /= np.linalg.norm(p, axis=1, keepdims=True)
        w = primitive_wrenches(p, -p, np.zeros(3), 1.0, 4).reshape(-1, 6)  # 12 wrenches
        q = brute_force_quality(w)
        assert _descent(w, rng.normal(size=6)) >= q - 1e-9  # from anywhere: a valid bound
        if q > 0:
            normal, offset = hull_facets(w)
            start = normal[np.argmin(offset)] + 0.5 * rng.normal(size=6)
            bound = _descent(w, start)
            assert bound >= q - 1e-9
            closed += 1
            hits += abs(bound - q) < 1e-8
            start_hits += abs(_descent(w, start, steps=0) - q) < 1e-8
    assert closed >= 30 and hits >= 0.85 * closed and start_hits < 0.7 * closed, (hits, start_hits, closed)


def test_the_facet_order_a_batch_learns_changes_no_decision():
    """The kernel walks first the facet that decided the previous candidate; a candidate's bound
    when undecided, and whether it is decided, must be what they are for it alone."""
    for seed in range(1, 4):
        lvl, rng = _sphere_level(seed=seed)
        anchor = np.array([0, 1, 2])
        while lvl.evaluate(anchor[None])[0] == 0.0:
            anchor = rng.choice(60, 3, replace=False)
        rows = np.array([rng.choice(60, 3, replace=False) for _ in range(400)])
        alone = np.array([lvl.refine(r[None], anchor)[0] for r in rows])
        assert np.array_equal(lvl.refine(rows, anchor), alone)
        decide = alone + rng.choice([-1e-6, 1e-6], len(rows))  # about half decided, at their last facet
        batch = lvl.refine(rows, anchor, decide=decide)
        assert np.array_equal(batch < decide, alone < decide)
        assert np.array_equal(batch[batch >= decide], alone[batch >= decide])


def test_learned_facets_of_a_grasp_bound_it_exactly_and_others_validly():
    lvl, rng = _sphere_level(seed=8)
    rows = np.array([rng.choice(60, 3, replace=False) for _ in range(300)])
    exact = lvl.evaluate(rows)
    fc = rows[exact > 0]
    anchor, learner = fc[0], fc[1]
    q = exact[(rows == learner).all(axis=1)][0]
    for order in ([0, 1, 2], [2, 0, 1]):  # whatever the slot order of the learned grasp
        lvl.refine(rows[:1], fc[2])
        lvl.refine(rows[:1], anchor)  # a new anchor: nothing learned yet
        assert np.all(np.isinf(lvl.refine(rows, anchor, part="none")))
        rest_alone = lvl.refine(rows, anchor, part="rest")
        lvl.evaluate(learner[None])
        assert lvl.learn(learner[order]) == lvl.learned_facets
        # a hull's own binding facet, transferred to itself, is its exact Q
        assert lvl.refine(learner[order][None], anchor, part="none")[0] == pytest.approx(q, abs=1e-9)
        # the pass over a batch walks learned facets first; the pass after it does not repeat them
        assert lvl.refine(learner[order][None], anchor, part="first")[0] == pytest.approx(q, abs=1e-9)
        assert np.array_equal(lvl.refine(rows, anchor, part="rest"), rest_alone)
    assert np.all(np.maximum(lvl.refine(rows, anchor, part="none"), 0.0) >= exact - 1e-9)


def test_primitive_wrenches_match_one_cross_product_per_cone_edge():
    rng = np.random.default_rng(2)
    p, n = rng.normal(size=(7, 3)), rng.normal(size=(7, 3))
    center, mu, k = np.array([0.1, -0.2, 0.3]), 0.7, 6
    w = primitive_wrenches(p, n, center, mu, k)
    a, b = tangents(n / np.linalg.norm(n, axis=1, keepdims=True))
    for i in range(7):
        unit = n[i] / np.linalg.norm(n[i])
        for j in range(k):
            t = 2 * np.pi * j / k
            f = unit + mu * (np.cos(t) * a[i] + np.sin(t) * b[i])
            assert np.allclose(w[i, j], np.concatenate([f, np.cross(p[i] - center, f)]), atol=1e-12)


def test_gathered_support_bound_is_the_min_over_directions_of_the_max_over_slots():
    rng = np.random.default_rng(6)
    support = rng.normal(size=(40, 37))
    index = rng.integers(0, 40, size=(500, 3))
    expected = support[index].max(axis=1).min(axis=1)  # (P, m, D) -> max over slots, min over directions
    assert np.array_equal(gathered_support_bound(support, index), expected)


def test_binding_facets_of_a_few_are_the_most_binding_usable_ones():
    """`learn`'s few facets come from a partial sort; they must be the head of the full order."""
    lvl, rng = _sphere_level(seed=9)
    k = lvl.wrenches.shape[1]
    checked = 0
    while checked < 20:
        row = rng.choice(60, 3, replace=False)
        key = tuple(sorted(row.tolist()))
        entry = lvl._hull(key)
        if entry is None:
            continue
        equations, simplices = entry
        order = np.argsort(-equations[:, -1], kind="stable")
        usable = [s for s in simplices[order] if np.bincount(s // k, minlength=3).max() <= 3]
        perm = np.argsort(row, kind="stable")
        for count in (1, 8, 4096):
            normals, spans = lvl._binding(key, row, count)
            assert np.array_equal(normals, equations[order[:count], :-1])
            want = np.array(usable[:count], dtype=np.int64).reshape(-1, 6)
            assert np.array_equal(spans, perm[want // k] * k + want % k)
        checked += 1


def test_a_descent_mid_walk_starts_from_the_facets_walked_so_far_and_the_walk_goes_on():
    """Undecided (decide = -inf): descending after K facets gives the minimum of the whole walk
    and of a descent from the best of its first K facets, computed apart."""
    lvl, rng = _sphere_level(seed=10)
    anchor = np.array([0, 1, 2])
    while lvl.evaluate(anchor[None])[0] == 0.0:
        anchor = rng.choice(60, 3, replace=False)
    rows = np.array([rng.choice(60, 3, replace=False) for _ in range(150)])
    lvl.refine(rows[:1], anchor)
    facets, none = lvl._simplices[:40], np.zeros((0, 6), dtype=np.int64)
    undecided = np.full(len(rows), -np.inf)
    walk = transferred_facet_bounds(lvl.wrenches, rows, none, facets, undecided, True, -1)
    for k in (1, 3, 10):
        head = transferred_facet_bounds(lvl.wrenches, rows, none, facets[:k], undecided, True, 10**6)
        mid = transferred_facet_bounds(lvl.wrenches, rows, none, facets, undecided, True, k)
        assert np.array_equal(mid, np.minimum(walk, head)), k
        assert (mid < walk - 1e-9).mean() > 0.2  # the descents do lower many bounds


def test_the_search_hulls_are_scipys_convex_hulls(monkeypatch):
    """`hull_arrays` (Qhull without ConvexHull's wrapper) returns exactly ConvexHull's arrays."""

    from scipy.spatial import _qhull

    real, calls = _qhull._Qhull, []

    def counted(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(_qhull, "_Qhull", counted)
    rng = np.random.default_rng(11)
    p = rng.normal(size=(200, 3, 3))
    p /= np.linalg.norm(p, axis=-1, keepdims=True)
    sets = primitive_wrenches(p, -p, np.zeros(3)).reshape(200, -1, 6)
    for w in sets:
        hull = convex_hull(w)
        arrays = hull_arrays(w)
        assert (hull is None) == (arrays is None)
        if hull is not None:
            assert np.array_equal(arrays[0], hull.equations) and np.array_equal(arrays[1], hull.simplices)
    few = rng.normal(size=(5, 6))  # fewer points than a 6D simplex: Qhull fails, None
    assert hull_arrays(few) is None and convex_hull(few) is None
    assert len(calls) == 201  # every hull above went the low-level way


def test_hull_arrays_fall_back_to_convex_hull_when_scipys_private_interface_differs(monkeypatch):

    def changed(*args, **kwargs):
        raise TypeError("an interface this code does not know")

    rng = np.random.default_rng(12)
    p = rng.normal(size=(3, 3)) / np.sqrt(3)
    w = primitive_wrenches(p, -p, np.zeros(3)).reshape(-1, 6)
    want = convex_hull(w)
    assert want is not None
    from scipy.spatial import _qhull

    monkeypatch.setattr(_qhull, "_Qhull", changed)
    got = hull_arrays(w)
    assert got is not None and np.array_equal(got[0], want.equations) and np.array_equal(got[1], want.simplices)


def grasp_wrenches(rng: np.random.Generator, count: int, m: int = 3, edges: int = 8, mu: float = 1.0) -> np.ndarray:
    """Wrench sets (count, m, k, 6) of random contacts on an ellipsoid, normals pointing inwards
    and tilted (many force-closed, many not)."""
    p = rng.normal(size=(count, m, 3))
    p /= np.linalg.norm(p, axis=-1, keepdims=True)
    p *= [1.0, 0.7, 0.4]
    n = -p + 0.4 * rng.normal(size=p.shape)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return primitive_wrenches(p, n, np.zeros(3), mu, edges)


def enumerated(w: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """`cone_facets` on one wrench set (m, k, 6): (count, equations, simplices)."""
    k = w.shape[1]
    eq = np.empty((cone_facet_capacity(k), 7))
    simplices = np.empty((len(eq), 6), dtype=np.int64)
    count = cone_facets(np.ascontiguousarray(w.reshape(-1, 6)), k, 1e-9, eq, simplices)
    return count, eq[: max(count, 0)], simplices[: max(count, 0)]


@pytest.mark.parametrize("edges", [3, 4, 5, 6, 8])
def test_enumerated_facets_are_the_hulls_facets(edges):
    """`cone_facets` finds exactly the facets a brute force over every 6 wrenches finds (each once,
    spanned by its simplex), for cones of 4, 5 and 8 edges."""
    rng = np.random.default_rng(edges)
    sets = grasp_wrenches(rng, 3 if edges == 8 else 12, edges=edges)
    for w in sets:
        count, eq, simplices = enumerated(w)
        assert count > 0
        ours = np.c_[eq[:, :6], -eq[:, 6]]
        want = brute_force_facets(w)
        assert len(ours) == len(want) == len(np.unique(np.round(ours, 7), axis=0))
        for row in ours:  # each of ours is one of the brute force's, and so the other way (same count)
            assert np.abs(want - row).max(axis=1).min() < 1e-6
        points = w.reshape(-1, 6)
        side = points @ eq[:, :6].T + eq[:, 6]
        assert side.max() < 1e-8  # every wrench inside every facet
        assert np.abs(np.take_along_axis(side, simplices.T, axis=0)).max() < 1e-8  # the simplex on it
        spans = points[simplices][:, 1:] - points[simplices][:, :1]
        assert (np.linalg.matrix_rank(spans, tol=1e-9) == 5).all()


def test_enumerated_hull_gives_qhulls_quality():
    """Q from `cone_hull` (the search's hulls) equals Qhull's on 400 grasps, force-closed or not."""
    rng = np.random.default_rng(5)
    sets = grasp_wrenches(rng, 400)
    ours = np.array([max(0.0, -cone_hull(w)[0][:, -1].max()) for w in sets])
    ours[ours <= FORCE_CLOSURE_TOL] = 0.0
    want = np.array([hull_quality(w.reshape(-1, 6)) for w in sets])
    assert 50 < (want > 0).sum() < 350  # both kinds are tested
    assert np.array_equal(ours > 0, want > 0)
    assert np.abs(ours - want).max() < 1e-9  # Qhull's joggle moves facets by about 1e-10


def test_enumerated_hull_leaves_other_grasps_to_qhull():
    """Grasps not of the enumerated form get Qhull's arrays: four contacts, frictionless contacts
    (each cone a single wrench), two contacts with the same wrenches (not in general position)."""
    rng = np.random.default_rng(6)
    four = grasp_wrenches(rng, 1, m=4)[0]
    flat = grasp_wrenches(rng, 1, mu=0.0)[0]
    twin = grasp_wrenches(rng, 1)[0]
    twin[2] = twin[1]
    for w in (four, flat, twin):
        if w.shape[0] == 3:
            assert enumerated(w)[0] == -1
        got, want = cone_hull(w), hull_arrays(w.reshape(-1, 6))
        assert (got is None) == (want is None)
        if want is not None:
            assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])


def test_enumerated_hull_of_symmetric_grasps_matches_qhull():
    """Exactly symmetric grasps (three contacts on the equator, 120 degrees apart, with and
    without a phase; their facets through several wrenches are what general position excludes)
    get Qhull's Q from `cone_hull` and the brute force's, enumerated or not."""
    for phase in (0.0, 0.3):
        p, n = equator(3, phase)
        w = primitive_wrenches(p, n, np.zeros(3), 1.0, 8)
        got = max(0.0, -cone_hull(w)[0][:, -1].max())
        assert got == pytest.approx(hull_quality(w.reshape(-1, 6)), abs=1e-9)
        assert got == pytest.approx(brute_force_quality(w), abs=1e-9)


def test_enumeration_refuses_inputs_it_was_not_made_for():
    """-1 (Qhull then) for wrenches off their cone ellipse by 1e-6 and for arrays of the wrong
    shape, instead of facets of something else or writes past a buffer."""
    w = grasp_wrenches(np.random.default_rng(8), 1)[0]
    assert enumerated(w)[0] > 0
    moved = w.copy()
    moved[1, 3, 2] += 1e-6
    assert enumerated(moved)[0] == -1
    points = np.ascontiguousarray(w.reshape(-1, 6))
    cap = cone_facet_capacity(8)
    small = np.empty((cap - 1, 7)), np.empty((cap - 1, 6), dtype=np.int64)
    assert cone_facets(points, 8, 1e-9, *small) == -1
    full = np.empty((cap, 7)), np.empty((cap, 6), dtype=np.int64)
    assert cone_facets(np.ascontiguousarray(points[:18]), 8, 1e-9, *full) == -1
    assert cone_facets(points, 2, 1e-9, *full) == -1
