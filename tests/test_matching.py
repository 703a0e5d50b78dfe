"""Eq. (5) by the hierarchy's nearest tables equals Eq. (5) by the k-d tree, with and without masks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from graspkit import api, hierarchy, matching, mesh, multilevel, restarts
from graspkit.settings import Settings
from graspkit.shapes import bean


@pytest.fixture(scope="module")
def bean_hierarchy():
    return hierarchy.build(mesh.prepare(*bean(3)), 3, 60)


def tree_match(h, lv, grasp, allowed):
    ids = np.arange(h.levels[lv].n_faces) if allowed is None else np.flatnonzero(allowed)
    return ids[matching.FaceMatcher(h.levels[lv].features[ids]).match(h.levels[lv + 1].features[grasp])]


def test_tables_list_the_nearest_faces_in_order(bean_hierarchy):
    h = bean_hierarchy
    assert len(h.nearest) == len(h.levels) - 1
    for lv, table in enumerate(h.nearest):
        fine, coarse = h.levels[lv].features, h.levels[lv + 1].features
        assert table.shape == (len(coarse), min(matching.NEAREST_K, len(fine)))
        for c in range(0, len(coarse), 7):  # brute force: sorted distances
            d = np.linalg.norm(fine - coarse[c], axis=1)
            assert np.allclose(d[table[c]], np.sort(d)[: table.shape[1]])


@pytest.mark.parametrize("masked", [False, True])
def test_table_matching_equals_the_tree(bean_hierarchy, masked):
    h = bean_hierarchy
    rng = np.random.default_rng(4)
    decided = 0
    for lv in range(len(h.levels) - 1):
        allowed = (rng.random(h.levels[lv].n_faces) > 0.5) if masked else None
        for _ in range(60):
            grasp = rng.choice(h.levels[lv + 1].n_faces, size=3, replace=False)
            grasp[1] = grasp[0] if rng.random() < 0.3 else grasp[1]  # contacts competing for one face
            got = matching.match_from_table(h.nearest[lv][grasp], allowed)
            if got is not None:
                decided += 1
                assert np.array_equal(got, tree_match(h, lv, grasp, allowed))
    assert decided > 100
    # a list with every face excluded is left to the tree
    assert matching.match_from_table(np.array([[0, 1]]), np.zeros(5, dtype=bool)) is None


@pytest.mark.parametrize("fingertip", [False, True])
def test_runs_are_the_same_with_and_without_tables(bean_hierarchy, fingertip):
    h = bean_hierarchy
    settings = Settings(levels=3, top_faces=60, fingertip=fingertip, finger_radius=0.12)
    model = mesh.prepare(*bean(3))
    runs = []
    for hier in (h, dataclasses.replace(h, nearest=())):
        strategies, _ = api.strategies(settings)
        problem = api.problem(hier, strategies, api.fingertip_masks("bean", model, hier, settings))
        runs.append([restarts.run_one(problem, start, seed)
                     for seed in range(3) for start in multilevel.starts_for(problem, 3, seed)])  # fmt: skip
    for a, b in zip(*runs, strict=True):
        assert np.array_equal(a.faces, b.faces) and a.quality == b.quality
        assert [lv.path for lv in a.levels] == [lv.path for lv in b.levels]
