"""Hierarchy, neighbourhoods, matching, objective and the hill climb."""

from __future__ import annotations

import numpy as np
import pytest

from graspkit import hierarchy as hier
from graspkit import mesh as meshmod
from graspkit import multilevel, restarts
from graspkit.initialize import Random
from graspkit.matching import FaceMatcher
from graspkit.neighborhood import Adaptive, Ring, ring
from graspkit.quality import L1, l1_quality
from graspkit.reachability import Centroid, centroid_reach, objective, penalty, span_reach
from graspkit.search import LevelObjective, hill_climb, level_quality, product
from graspkit.shapes import bean, icosphere


@pytest.fixture(scope="module")
def sphere_level():
    v, f = icosphere(3)
    return hier.make_level(v, f)


@pytest.fixture(scope="module")
def bean_hierarchy():
    return hier.build(meshmod.prepare(*bean(3)), steps=2, top_faces=100)


@pytest.fixture(scope="module")
def small_hierarchy():
    return hier.build(meshmod.prepare(*bean(2)), steps=1, top_faces=100)


def test_reach_and_theta_by_hand():
    # equilateral triangle with circumradius 0.6: every contact is 0.6 from the centroid
    t = 2 * np.pi * np.arange(3) / 3
    p = np.stack([0.6 * np.cos(t), 0.6 * np.sin(t), np.zeros(3)], axis=1)[None]
    assert centroid_reach(p)[0] == pytest.approx(0.6)
    assert span_reach(p)[0] == pytest.approx(0.6 * np.sqrt(3) / 2)
    # Eq. (2): Q - (exp(alpha (R - r)) - 1) when R > r, Q otherwise
    assert objective(np.array([0.2]), np.array([0.6]), 0.5, 4.0)[0] == pytest.approx(0.2 - (np.exp(0.4) - 1))
    assert objective(np.array([0.2]), np.array([0.4]), 0.5, 4.0)[0] == pytest.approx(0.2)
    assert penalty(np.array([0.5]), 0.5, 4.0)[0] == 0.0


def test_ring_sizes_on_an_icosphere(sphere_level):
    faces = sphere_level.faces
    valence = np.bincount(faces.reshape(-1))
    for f in range(0, len(faces), 37):
        # inclusion-exclusion over the three corners: sum of valences - 3 shared edges x 2 + 1
        assert len(ring(sphere_level.adjacency, f, 1)) == valence[faces[f]].sum() - 5
    # on the regular (valence-6) part a face's 2-ring has 1 + 12 + 24 = 37 faces
    regular = [f for f in range(len(faces)) if np.all(valence[faces[ring(sphere_level.adjacency, f, 2)]] == 6)]
    assert regular and all(len(ring(sphere_level.adjacency, f, 2)) == 37 for f in regular[:20])
    assert np.array_equal(ring(sphere_level.adjacency, 5, 0), [5])
    r3 = ring(sphere_level.adjacency, 5, 3)
    assert set(ring(sphere_level.adjacency, 5, 2)) < set(r3)


def test_neighborhood_strategies(sphere_level):
    g = np.array([0, 100, 200])
    assert [len(s) for s in Ring(2)(sphere_level.adjacency, g, True)] == [
        len(ring(sphere_level.adjacency, f, 2)) for f in g
    ]
    a = Adaptive()
    assert [len(s) for s in a(sphere_level.adjacency, g, True)] == [len(ring(sphere_level.adjacency, f, 1)) for f in g]
    assert [len(s) for s in a(sphere_level.adjacency, g, False)] == [len(ring(sphere_level.adjacency, f, 2)) for f in g]


def test_hierarchy_follows_eq3():
    m = meshmod.prepare(*icosphere(4))
    h = hier.build(m, steps=4, top_faces=100)
    sizes = h.faces_per_level
    gamma = (100 / 5120) ** 0.25
    assert sizes[0] == 5120 and len(sizes) == 5
    for lv, n in enumerate(sizes):
        assert abs(n - 5120 * gamma**lv) <= 0.05 * 5120 * gamma**lv + 4
    assert hier.level_sizes(80, 4, 100) == [80]
    small = hier.build(meshmod.prepare(*icosphere(1)), steps=4, top_faces=100)
    assert small.faces_per_level == [80] and "no coarsening" in small.notes[0]


def test_matching_is_the_identity_between_a_level_and_itself(sphere_level):
    matcher = FaceMatcher(sphere_level.features)
    g = np.array([3, 77, 401, 1000])
    assert np.array_equal(matcher.match(sphere_level.features[g]), g)
    # duplicate queries are kept on distinct faces
    twice = matcher.match(sphere_level.features[[3, 3]])
    assert twice[0] == 3 and twice[1] != 3


def test_product_drops_repeats_and_duplicates():
    rows = product([np.array([1, 2]), np.array([1, 2]), np.array([3])])
    assert rows.tolist() == [[1, 2, 3]]


def test_product_is_the_first_of_each_distinct_set_in_product_order():
    """Against itertools, for disjoint sets (every row kept) and for overlapping ones."""
    import itertools

    rng = np.random.default_rng(0)
    for overlap in (False, True):
        for _ in range(20):
            pool = rng.permutation(30)
            sizes = rng.integers(1, 6, size=3)
            if overlap:
                sets = [rng.choice(12, size, replace=False) for size in sizes]
            else:
                cuts = np.cumsum(sizes)
                sets = [pool[c - n : c] for c, n in zip(cuts, sizes, strict=True)]
            expected, seen = [], set()
            for row in itertools.product(*[s.tolist() for s in sets]):
                key = frozenset(row)
                if len(key) == len(row) and key not in seen:
                    seen.add(key)
                    expected.append(list(row))
            assert product(sets).tolist() == expected


def climb_on(level, center, seed, neighborhood=None, **kw):
    obj = LevelObjective(level, level_quality(L1(), level, center), Centroid(), 0.5, 4.0, **kw)
    start = Random()(level, 3, np.random.default_rng(seed), obj)[0]
    return hill_climb(obj, neighborhood or Adaptive(), start), obj


def test_theta_never_decreases_along_a_climb(bean_hierarchy):
    level, center = bean_hierarchy.levels[1], bean_hierarchy.center
    for seed in range(3):
        climb, _ = climb_on(level, center, seed)
        path = np.array(climb.path)
        pts, nrm = level.midpoints[path], level.normals[path]
        theta = objective(l1_quality(pts, nrm, center), centroid_reach(pts), 0.5, 4.0)
        assert np.all(np.diff(theta) > 0)
        assert theta[-1] == pytest.approx(climb.theta, abs=1e-9)
        assert climb.steps == len(path) - 1


def test_pruned_and_exhaustive_search_return_the_same_grasp(bean_hierarchy):
    level, center = bean_hierarchy.levels[-1], bean_hierarchy.center
    for seed in range(2):
        fast, fobj = climb_on(level, center, seed, Ring(1))
        slow, sobj = climb_on(level, center, seed, Ring(1), exhaustive=True)
        assert fast.path == slow.path
        assert fast.theta == slow.theta
        assert fobj.evaluations < sobj.evaluations


def test_multilevel_run_is_reproducible_and_matches_exhaustive(small_hierarchy):
    bean_hierarchy = small_hierarchy

    def run(exhaustive, neighborhood):
        s = multilevel.Strategies(L1(), Centroid(), neighborhood, Random(), exhaustive=exhaustive)
        p = multilevel.Problem(bean_hierarchy, s)
        return multilevel.refine_multilevel(p, multilevel.starts_for(p, 3, 7)[0], 7)

    a, b, c = run(False, Ring(1)), run(False, Ring(1)), run(True, Ring(1))
    assert a.faces.tolist() == b.faces.tolist() == c.faces.tolist()
    assert [lv.path for lv in a.levels] == [lv.path for lv in c.levels]
    assert [lv.level for lv in a.levels] == list(range(len(bean_hierarchy.levels) - 1, -1, -1))
    lv0 = bean_hierarchy.levels[0]
    q = l1_quality(lv0.midpoints[a.faces][None], lv0.normals[a.faces][None], bean_hierarchy.center)[0]
    assert q == pytest.approx(a.quality, abs=1e-9)
    d = run(False, Adaptive())
    assert d.faces.tolist() == run(False, Adaptive()).faces.tolist()


def test_allowed_faces_restrict_the_search(bean_hierarchy):
    allowed = [np.ones(lv.n_faces, bool) for lv in bean_hierarchy.levels]
    for a, lv in zip(allowed, bean_hierarchy.levels, strict=True):
        a[lv.midpoints[:, 0] > 0.3] = False
    s = multilevel.Strategies(L1(), Centroid(), Adaptive(), Random())
    p = multilevel.Problem(bean_hierarchy, s, allowed=allowed)
    run = multilevel.refine_multilevel(p, multilevel.starts_for(p, 3, 1)[0], 1)
    for rec in run.levels:
        visited = np.array(rec.path).reshape(-1)
        assert allowed[rec.level][visited].all()


def test_two_workers_return_the_runs_of_one_in_order(small_hierarchy):
    s = multilevel.Strategies(L1(), Centroid(), Adaptive(), Random())
    p = multilevel.Problem(small_hierarchy, s)
    tasks = [(multilevel.starts_for(p, 3, seed)[0], seed) for seed in range(4)]
    one = restarts.run_all(p, tasks, 1)
    two = restarts.run_all(p, tasks, 2)
    assert [r.seed for r in two] == [0, 1, 2, 3]
    assert [r.faces.tolist() for r in one] == [r.faces.tolist() for r in two]
    assert [r.objective for r in one] == [r.objective for r in two]


def test_pruned_best_is_the_exhaustive_best_on_a_scanned_mesh(shared_mesh):
    """Scanned faces have noisy normals, so neighbours' hulls differ more than on a smooth bean."""
    mesh = meshmod.load(shared_mesh("bunny.off"))
    level = hier.make_level(mesh.vertices, mesh.faces)
    center = mesh.center_of_mass
    rng = np.random.default_rng(21)
    fast_q, slow_q = level_quality(L1(), level, center), level_quality(L1(), level, center)
    closed = 0
    for _ in range(6):
        anchor = rng.choice(level.n_faces, 3, replace=False)
        fast = LevelObjective(level, fast_q, Centroid(), 0.5, 4.0)
        slow = LevelObjective(level, slow_q, Centroid(), 0.5, 4.0, exhaustive=True)
        theta, q, _ = fast.score(anchor)
        closed += q > 0
        rows = product([ring(level.adjacency, int(f), 1) for f in anchor])
        assert fast.best(rows, anchor, theta) == slow.best(rows, anchor, theta)
        assert fast.evaluations < slow.evaluations / 5
    assert 0 < closed < 6  # both kinds of anchor were tried
