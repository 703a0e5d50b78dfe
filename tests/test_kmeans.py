"""The k-means initialiser of Sec. V-F: clusters, the 20 combinations for m = 3, best grasps, seeds."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from conftest import cli_in_process

from graspkit import hierarchy as hier
from graspkit.errors import GraspkitError
from graspkit.initialize import KMeans, kmeans
from graspkit.quality import L1, l1_quality
from graspkit.reachability import centroid_reach, penalty
from graspkit.search import LevelObjective, level_quality
from graspkit.shapes import bean, icosphere, write_off


def objective_for(level, allowed=None):
    return LevelObjective(level, level_quality(L1(), level, np.zeros(3)), centroid_reach, 0.5, 4.0, allowed=allowed)


@pytest.fixture(scope="module")
def level():
    return hier.make_level(*icosphere(1))  # 80 faces


def labels_of(sets, n):
    out = np.full(n, -1)
    for c, s in enumerate(sets):
        out[s] = c
    return out


def test_kmeans_recovers_well_separated_blobs():
    rng = np.random.default_rng(0)
    centres = np.eye(6) * 5
    truth = np.repeat(np.arange(6), 30)
    data = centres[truth] + rng.normal(scale=0.1, size=(180, 6))
    labels, found = kmeans(data, 6, np.random.default_rng(1))
    # the partition is the true one up to renaming the clusters
    assert len(set(zip(truth.tolist(), labels.tolist(), strict=True))) == 6
    assert np.allclose(np.sort(found, axis=0), np.sort(centres, axis=0), atol=0.1)
    with pytest.raises(ValueError):
        kmeans(data[:3], 6, rng)


def test_six_nonempty_clusters_of_the_6d_face_features(level):
    sets = KMeans().cluster(level, objective_for(level), np.random.default_rng(0))
    assert len(sets) == 6 and all(len(s) for s in sets)
    assert np.array_equal(np.sort(np.concatenate(sets)), np.arange(level.n_faces))
    # each face is nearer (in 6D) to its own cluster's mean than to any other's
    feats = level.features
    means = np.stack([feats[s].mean(axis=0) for s in sets])
    nearest = np.argmin(((feats[:, None] - means[None]) ** 2).sum(axis=2), axis=1)
    assert np.array_equal(nearest, labels_of(sets, level.n_faces))


@pytest.mark.parametrize(("contacts", "expected"), [(3, 20), (2, 15), (4, 15)])
def test_one_start_per_combination_of_clusters(level, contacts, expected):
    init = KMeans(samples=8)
    starts = init(level, contacts, np.random.default_rng(0), objective_for(level))
    assert starts.shape == (expected, contacts) and starts.dtype == np.int64
    labels = labels_of(init.cluster(level, objective_for(level), np.random.default_rng(0)), level.n_faces)
    combos = [tuple(sorted(labels[row])) for row in starts]
    assert sorted(combos) == sorted(itertools.combinations(range(6), contacts))


def test_each_start_is_the_best_grasp_of_its_combination():
    small = hier.make_level(*icosphere(0))  # 20 faces: every product is small enough to enumerate
    init = KMeans(samples=10_000)
    starts = init(small, 3, np.random.default_rng(4), objective_for(small))
    sets = init.cluster(small, objective_for(small), np.random.default_rng(4))
    for row, combo in zip(starts, itertools.combinations(range(6), 3), strict=True):
        grid = np.array(list(itertools.product(*[sets[c] for c in combo])))
        q = l1_quality(small.midpoints[grid], small.normals[grid], np.zeros(3))
        pen = penalty(centroid_reach(small.midpoints[grid]), 0.5, 4.0)
        best = np.lexsort((np.arange(len(grid)), pen, -np.round(q, 9)))[0]
        got = l1_quality(small.midpoints[row][None], small.normals[row][None], np.zeros(3))[0]
        assert got == pytest.approx(q[best], abs=1e-9)
        assert set(row.tolist()) <= set(grid.reshape(-1).tolist())


def test_deterministic_under_the_seed_and_honours_allowed(level):
    init = KMeans(samples=8)
    a = init(level, 3, np.random.default_rng(11), objective_for(level))
    b = init(level, 3, np.random.default_rng(11), objective_for(level))
    assert np.array_equal(a, b)
    allowed = level.midpoints[:, 0] > -0.3
    c = init(level, 3, np.random.default_rng(11), objective_for(level, allowed))
    assert len(c) == 20 and allowed[c].all()


def test_impossible_requests_are_user_errors(level):
    with pytest.raises(GraspkitError, match="7 contacts need at least 7 clusters"):
        KMeans()(level, 7, np.random.default_rng(0), objective_for(level))
    few = np.zeros(level.n_faces, bool)
    few[:4] = True
    with pytest.raises(GraspkitError, match="4 allowed top-level faces, fewer than 6 clusters"):
        KMeans()(level, 3, np.random.default_rng(0), objective_for(level, few))
    with pytest.raises(ValueError):
        KMeans(clusters=0)


def test_cli_runs_from_every_kmeans_start_and_reports_each(tmp_path):
    mesh = tmp_path / "bean.off"
    write_off(str(mesh), *bean(2))
    args = ["run", str(mesh), "--levels", "1", "--top-faces", "60"]
    args += ["--no-collision", "--workers", "1", "--init", "kmeans", "--opt", "clusters=4", "--opt", "samples=8"]
    args += ["--seed", "3", "--json", str(tmp_path / "r.json")]
    out = cli_in_process(*args)
    assert out.returncode == 0, out.stderr
    doc = json.loads((tmp_path / "r.json").read_text())
    assert len(doc["runs"]) == 4  # C(4, 3) combinations of 4 clusters
    assert "4 run(s)" in out.stderr and out.stderr.count("run ") >= 4
    assert len({tuple(r["start_faces"]) for r in doc["runs"]}) == 4


def test_grasp_filter_limits_the_candidates_and_drops_infeasible_combinations(level):
    obj = objective_for(level)
    plain = KMeans(samples=8)(level, 3, np.random.default_rng(2), obj)
    labels = labels_of(KMeans(samples=8).cluster(level, obj, np.random.default_rng(2)), level.n_faces)
    banned = plain[0][0]  # every grasp with this face fails, so its cluster's combinations must avoid it
    obj.grasp_filter = lambda rows: ~np.any(rows == banned, axis=1)
    starts = KMeans(samples=8)(level, 3, np.random.default_rng(2), obj)
    assert len(starts) == 20 and not np.any(starts == banned)
    obj.grasp_filter = lambda rows: ~np.isin(labels[rows], [0]).any(axis=1)  # cluster 0 is unusable
    starts = KMeans(samples=8)(level, 3, np.random.default_rng(2), obj)
    assert len(starts) == 10 and not np.any(labels[starts] == 0)  # C(5, 3) combinations remain
