"""Proofs that no grasp is force-closed (graspkit.infeasibility) and the runs that use them."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from graspkit import hierarchy as hier
from graspkit import infeasibility, multilevel, quality, restarts
from graspkit import mesh as meshmod
from graspkit.infeasibility import PROOF_MARGIN, prove_no_force_closure, separating_direction
from graspkit.initialize import Random
from graspkit.metrics import SignedL1
from graspkit.neighborhood import Adaptive, Ring
from graspkit.quality import L1, l1_quality
from graspkit.reachability import Centroid
from graspkit.shapes import box, icosphere, spherical_cap, write_off


def random_grasps(points, normals, rng, count=300, m=3):
    idx = np.array([rng.choice(len(points), m, replace=False) for _ in range(count)])
    return points[idx], normals[idx]


def test_normals_in_a_half_space_are_proven_and_every_grasp_has_q_zero():
    rng = np.random.default_rng(0)
    # inward normals within 30 degrees of -z: with mu = 1 every cone edge stays within 75 degrees
    tilt, turn = np.radians(30) * np.sqrt(rng.random(200)), 2 * np.pi * rng.random(200)
    normals = np.stack([np.sin(tilt) * np.cos(turn), np.sin(tilt) * np.sin(turn), -np.cos(tilt)], axis=1)
    points = rng.normal(size=(200, 3))
    proof = prove_no_force_closure(points, normals, np.zeros(3), mu=1.0, edges=8)
    assert proof is not None and proof.kind == "force half-space"
    assert proof.margin > PROOF_MARGIN and proof.direction[2] > 0.99
    w = quality.primitive_wrenches(points, normals, np.zeros(3), 1.0, 8)[..., :3].reshape(-1, 3)
    assert (w @ proof.direction).max() <= -proof.margin + 1e-12  # the certificate holds row by row
    for m in (3, 5):
        assert np.all(l1_quality(*random_grasps(points, normals, rng, m=m), np.zeros(3)) == 0.0)
    # friction wide enough to tip a cone edge past the horizontal: no force half-space any more
    assert prove_no_force_closure(points, normals, np.zeros(3), mu=2.0, edges=8) is None


def test_a_ratchet_is_proven_in_wrench_space_only():
    # contacts around the z axis pushing clockwise: forces point every way, torques about z never up
    phi = 2 * np.pi * np.arange(24) / 24
    points = np.stack([np.cos(phi), np.sin(phi), 0.1 * np.sin(3 * phi)], axis=1)
    normals = np.stack([np.sin(phi), -np.cos(phi), np.zeros(24)], axis=1)
    forces = quality.primitive_wrenches(points, normals, np.zeros(3), 0.5, 8)[..., :3].reshape(-1, 3)
    assert separating_direction(forces) is None
    proof = prove_no_force_closure(points, normals, np.zeros(3), mu=0.5, edges=8)
    assert proof is not None and proof.kind == "wrench half-space"
    assert abs(proof.direction[5]) > 0.9  # the twist is a turn about z
    rng = np.random.default_rng(1)
    assert np.all(l1_quality(*random_grasps(points, normals, rng), np.zeros(3), 0.5, 8) == 0.0)


@pytest.mark.parametrize("shape", [icosphere(2), box((1.0, 0.6, 0.4), 3)], ids=["sphere", "box"])
def test_closed_shapes_are_not_proven(shape):
    level = hier.make_level(*shape)
    center = shape[0].mean(axis=0)
    assert prove_no_force_closure(level.midpoints, level.normals, center, mu=1.0, edges=8) is None
    assert prove_no_force_closure(level.midpoints, level.normals, center, mu=0.1, edges=4) is None


def test_no_contacts_prove_nothing():
    assert prove_no_force_closure(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(3)) is None


@pytest.fixture(scope="module")
def cap_hierarchy():
    return hier.build(meshmod.prepare(*spherical_cap()), steps=4, top_faces=100)


@pytest.fixture(scope="module")
def tiny_cap_hierarchy():
    v, f = spherical_cap(40.0, 2)
    return hier.build(meshmod.prepare(v, f), steps=1, top_faces=30)


def problem(h, exhaustive=False, prove=True, neighborhood=None, q=None, objective="feasible"):
    s = multilevel.Strategies(
        q or L1(), Centroid(), neighborhood or Adaptive(), Random(), exhaustive=exhaustive, objective=objective
    )
    return multilevel.Problem(h, s, prove=prove)


def run(p, seed):
    return restarts.run_one(p, multilevel.starts_for(p, 3, seed)[0], seed)


@pytest.fixture
def hull_count(monkeypatch):
    """Counts the hulls of the per-level evaluators (`cone_hull`) and of the rest (Qhull's)."""
    calls = [0]

    def counting(inner):
        def counted(w):
            calls[0] += 1
            return inner(w)

        return counted

    monkeypatch.setattr(quality, "convex_hull", counting(quality.convex_hull))
    monkeypatch.setattr(quality, "cone_hull", counting(quality.cone_hull))
    return calls


def test_cap_run_reports_the_proof_without_hulls(cap_hierarchy, hull_count):
    p = problem(cap_hierarchy)
    for seed in range(3):
        r = run(p, seed)
        assert r.quality == 0.0 and not r.feasible
        assert r.infeasible is not None and r.infeasible["proof"] == "force half-space"
        assert r.infeasible["levels"] == list(range(len(cap_hierarchy.levels)))
        assert "no force-closed grasp exists" in r.infeasible["reason"]
        assert r.evaluations <= 3 * len(r.levels)  # only the climbs' own grasps, each Q = 0 without a hull
    assert hull_count[0] == 0


def test_cap_run_without_the_proof_pays_hulls_for_the_same_grasps(cap_hierarchy, hull_count):
    for seed in range(3):
        fast = run(problem(cap_hierarchy), seed)
        hull_count[0] = 0
        slow = run(problem(cap_hierarchy, prove=False), seed)
        assert hull_count[0] > 0 and slow.infeasible is None
        assert sorted(fast.faces.tolist()) == sorted(slow.faces.tolist())
        assert [lv.path for lv in fast.levels] == [lv.path for lv in slow.levels]
        assert fast.objective == slow.objective and fast.reachability == slow.reachability


@pytest.mark.parametrize("objective", ["feasible", "paper"])
def test_proven_runs_equal_the_exhaustive_runs(tiny_cap_hierarchy, objective):
    for seed in range(2):
        fast = run(problem(tiny_cap_hierarchy, neighborhood=Ring(1), objective=objective), seed)
        exact = run(problem(tiny_cap_hierarchy, exhaustive=True, neighborhood=Ring(1), objective=objective), seed)
        assert exact.evaluations > 10 * fast.evaluations  # exhaustive hulls every candidate
        assert exact.infeasible == fast.infeasible and fast.infeasible is not None
        assert fast.faces.tolist() == exact.faces.tolist()
        assert [lv.path for lv in fast.levels] == [lv.path for lv in exact.levels]
        assert (fast.objective, fast.quality, fast.reachability) == (exact.objective, exact.quality, exact.reachability)


def test_signed_quality_keeps_its_search_but_reports_the_proof(tiny_cap_hierarchy):
    p = problem(tiny_cap_hierarchy, q=SignedL1(), neighborhood=Ring(1), objective="paper")
    r = run(p, 0)
    assert r.infeasible is not None and r.quality < 0  # minus the depth: no shortcut to Q = 0
    assert not isinstance(p._quality[0], infeasibility.ProvenNotForceClosed)


def test_closed_mesh_runs_are_unchanged():
    h = hier.build(meshmod.prepare(*icosphere(2)), steps=1, top_faces=100)
    p = problem(h)
    assert all(p.proof(lv) is None for lv in range(len(h.levels)))
    assert run(p, 0).infeasible is None


def test_cli_cap_exits_3_with_the_reason_in_the_json(tmp_path):
    mesh, out = tmp_path / "cap.off", tmp_path / "cap.json"
    write_off(str(mesh), *spherical_cap())
    res = subprocess.run(
        [sys.executable, "-m", "graspkit", "run", str(mesh), "--workers", "1", "--no-cache", "--json", str(out)],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 3, res.stderr  # a result was written, but it holds no grasp
    doc = json.loads(out.read_text())
    assert doc["grasp"]["force_closed"] is False and doc["grasp"]["quality"] == 0.0
    assert doc["infeasible"]["proof"] == "force half-space" and doc["infeasible"]["faces"] > 0
    assert doc["evaluations"] <= 3 * len(doc["runs"][0]["levels"])
    assert "no grasp: no force-closed grasp exists" in res.stdout


# --------------------------------------------------------------------------- the LP-free certificate


def _both_ways(monkeypatch, *args):
    """prove_no_force_closure with the hull certificate and with the LPs alone."""
    monkeypatch.setattr(infeasibility, "CERTIFY", True)
    fast = prove_no_force_closure(*args)
    monkeypatch.setattr(infeasibility, "CERTIFY", False)
    slow = prove_no_force_closure(*args)
    monkeypatch.setattr(infeasibility, "CERTIFY", True)
    return fast, slow


def test_hull_certificate_bounds_the_lp_value():
    rng = np.random.default_rng(3)
    for d in (3, 6):
        for _ in range(40):
            v = rng.normal(size=(int(rng.integers(2, 200)), d)) + rng.uniform(0, 2) * rng.normal(size=d)
            cert = infeasibility.hull_certificate(v)
            found = separating_direction(v)
            if cert is not None:  # weights on rows, summing to 1, whose combination is ~ the origin
                rows, w = cert
                assert np.all(w >= 0) and abs(w.sum() - 1) < 1e-12 and len(rows) <= d + 1
                assert np.abs(w @ v[rows]).sum() <= PROOF_MARGIN
                assert found is None or found[2] <= PROOF_MARGIN  # so no LP finds a proof
            if found is not None and found[2] > PROOF_MARGIN:
                assert cert is None


@pytest.mark.parametrize("shape", [icosphere(2), box((1.0, 0.6, 0.4), 3)], ids=["sphere", "box"])
def test_closed_shapes_are_settled_by_the_certificate_without_an_lp(shape, monkeypatch):
    level = hier.make_level(*shape)
    center = shape[0].mean(axis=0)
    assert infeasibility.hull_certificate(level.normals) is not None
    wrenches = np.concatenate([level.normals, np.cross(level.midpoints - center, level.normals)], axis=1)
    assert infeasibility.hull_certificate(wrenches) is not None

    def no_lp(_):
        raise AssertionError("an LP ran on a closed shape")

    monkeypatch.setattr(infeasibility, "separating_direction", no_lp)
    assert prove_no_force_closure(level.midpoints, level.normals, center, mu=1.0, edges=8) is None


def test_sets_without_grasps_are_still_proven_and_agree_with_the_lps(monkeypatch):
    rng = np.random.default_rng(4)
    proven = 0
    for trial in range(150):
        n_rows = int(rng.integers(3, 150))
        spread = rng.uniform(0.0, np.pi)  # normals within `spread` of -z: from a flat patch to a sphere
        tilt, turn = spread * np.sqrt(rng.random(n_rows)), 2 * np.pi * rng.random(n_rows)
        normals = np.stack([np.sin(tilt) * np.cos(turn), np.sin(tilt) * np.sin(turn), -np.cos(tilt)], axis=1)
        points = -normals * rng.uniform(0.5, 1.5, (n_rows, 1)) if trial % 2 else rng.normal(size=(n_rows, 3))
        mu, edges = float(rng.choice([0.2, 0.5, 1.0, 2.0])), int(rng.choice([4, 8]))
        fast, slow = _both_ways(monkeypatch, points, normals, np.zeros(3), mu, edges)
        assert (fast is None) == (slow is None)
        if fast is not None:
            proven += 1
            assert fast.to_dict() == slow.to_dict()
    assert proven > 20
    for shape in (spherical_cap(), spherical_cap(40.0, 2)):  # open caps: proven, as before
        level = hier.make_level(*shape)
        fast, slow = _both_ways(monkeypatch, level.midpoints, level.normals, shape[0].mean(axis=0), 1.0, 8)
        assert fast is not None and fast.to_dict() == slow.to_dict()


def test_a_closed_mesh_run_imports_no_optimizer(tmp_path):
    mesh = tmp_path / "sphere.off"
    write_off(str(mesh), *icosphere(2))
    probe = (
        "import sys, graspkit; graspkit.synthesize(sys.argv[1], workers=1, cache=False);"
        "print('scipy.optimize' in sys.modules)"
    )
    res = subprocess.run([sys.executable, "-c", probe, str(mesh)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "False"
