"""graspkit-isotropy: conformance with graspkit.testing, values by an independent SVD, registration."""

from __future__ import annotations

import numpy as np
import pytest
from graspkit_isotropy import Isotropy, MinSingular

from graspkit.plugin import registry
from graspkit.testing import check_quality_plugin, equator_grasp, random_grasps, sphere_level


@pytest.mark.parametrize("cls", [MinSingular, Isotropy])
def test_passes_graspkit_conformance_checks(cls):
    check_quality_plugin(cls())
    check_quality_plugin(cls(gate=False), force_closure=False)


def grasp_matrix_svd(points, center):
    """sigma(G) from the explicit 6 x 3m grasp matrix: a second, independent computation."""
    blocks = []
    for p in points - center:
        skew = np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])
        blocks.append(np.vstack([np.eye(3), skew]))
    return np.linalg.svd(np.hstack(blocks), compute_uv=False)


def test_values_match_an_explicit_svd_of_the_grasp_matrix():
    level, center = sphere_level(), np.array([0.1, -0.2, 0.05])
    grasps = random_grasps(level, 10, 4, seed=5)
    pts, nrm = level.midpoints[grasps], level.normals[grasps]
    ms, iso = MinSingular(gate=False)(pts, nrm, center), Isotropy(gate=False)(pts, nrm, center)
    for i, g in enumerate(pts):
        s = grasp_matrix_svd(g, center)
        assert ms[i] == pytest.approx(s.min(), abs=1e-9)
        assert iso[i] == pytest.approx(s.min() / s.max(), abs=1e-9)


def test_rotating_the_grasp_about_the_centre_changes_nothing():
    level = sphere_level()
    g = equator_grasp(level)
    pts, nrm = level.midpoints[g][None], level.normals[g][None]
    a = 0.7
    rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    for metric in (MinSingular(gate=False), Isotropy(gate=False)):
        assert metric(pts @ rot.T, nrm @ rot.T, np.zeros(3))[0] == pytest.approx(metric(pts, nrm, np.zeros(3))[0])


def test_gate_zeroes_grasps_that_are_not_force_closed():
    level = sphere_level()
    # three faces around one pole: normals nearly parallel, never force-closed
    pole = np.argsort(-level.midpoints[:, 2])[:3]
    pts, nrm = level.midpoints[pole][None], level.normals[pole][None]
    assert MinSingular(gate=False)(pts, nrm, np.zeros(3))[0] > 0
    assert MinSingular()(pts, nrm, np.zeros(3))[0] == 0.0
    good = equator_grasp(level)
    assert MinSingular()(level.midpoints[good][None], level.normals[good][None], np.zeros(3))[0] > 0


def test_registered_through_entry_points():
    for name, cls in (("min-singular", MinSingular), ("isotropy", Isotropy)):
        entry = registry.entries("quality")[name]
        assert entry.distribution == "graspkit-isotropy" and entry.problem is None
        assert isinstance(registry.create("quality", name, gate="false"), cls)
    with pytest.raises(registry.GraspkitError, match="valid: edges, gate, lever, mu"):
        registry.create("quality", "isotropy", nope=1)
