"""Fingertip collision checking: hand-built geometry with known answers, and the search integration."""

from __future__ import annotations

import json

import fcl
import numpy as np
import pytest
from typer.testing import CliRunner

from graspkit import collision as col
from graspkit import hierarchy as hier
from graspkit import mesh as meshmod
from graspkit import multilevel
from graspkit.cli import app
from graspkit.initialize import Random
from graspkit.neighborhood import Adaptive
from graspkit.quality import L1
from graspkit.reachability import Centroid
from graspkit.shapes import bean, icosphere, write_off

UP = np.array([[0.0, 0.0, -1.0]])  # inward normal of a floor whose outside is +z


def quads(corners: list[tuple]) -> tuple[np.ndarray, np.ndarray]:
    """A triangle soup of planar quads, each given by 4 corners in order."""
    v = np.array([p for q in corners for p in q], dtype=np.float64)
    f = np.array([[4 * i, 4 * i + 1, 4 * i + 2] for i in range(len(corners))] +
                 [[4 * i, 4 * i + 2, 4 * i + 3] for i in range(len(corners))])  # fmt: skip
    return v, f


def slot(width: float, depth: float = 1.0, ceiling: float | None = None) -> col.ObjectModel:
    """A floor z = 0 between walls x = +-width/2 rising to z = depth, optionally a ceiling."""
    w, big = width / 2.0, 5.0
    parts = [
        ((-w, -big, 0), (w, -big, 0), (w, big, 0), (-w, big, 0)),
        ((-w, -big, 0), (-w, big, 0), (-w, big, depth), (-w, -big, depth)),
        ((w, -big, 0), (w, big, 0), (w, big, depth), (w, -big, depth)),
    ]
    if ceiling is not None:
        parts.append(((-w, -big, ceiling), (w, -big, ceiling), (w, big, ceiling), (-w, big, ceiling)))
    return col.ObjectModel(*quads(parts))


def test_segment_distance_by_hand():
    o = np.zeros(3)
    x, y, z = np.eye(3)
    # parallel segments one apart; perpendicular skew segments; collinear with a gap; point to segment
    assert col.segment_distance(o, x, o + y, x + y) == pytest.approx(1.0)
    assert col.segment_distance(-x, x, 0.5 * z - y, 0.5 * z + y) == pytest.approx(0.5)
    assert col.segment_distance(o, x, 3 * x, 4 * x) == pytest.approx(2.0)
    assert col.segment_distance(o, o, 2 * y - x, 2 * y + x) == pytest.approx(2.0)
    assert col.segment_distance(o, o, 3 * z, 3 * z) == pytest.approx(3.0)
    # the closest points are past an end of one segment: (1,0,0)-(2,1,0) against the y axis segment
    assert col.segment_distance(x, 2 * x + y, o, y) == pytest.approx(1.0)


def test_fingertip_on_a_flat_face_is_accepted_and_in_a_narrow_slot_rejected():
    r = 0.1
    finger = col.Fingertip(r)
    p = np.zeros((1, 3))
    floor = col.ObjectModel(*quads([((-5, -5, 0), (5, -5, 0), (5, 5, 0), (-5, 5, 0))]))
    assert not floor.collides(p, UP, finger)[0]
    # the sphere centred r above the floor is (r - tol) in radius: exactly tol clear of the floor
    assert floor.clearance(p, UP, finger)[0] == pytest.approx(finger.shrink)
    # a slot one radius wide: walls r/2 from the centre, well inside r - tol
    assert slot(r).collides(p, UP, finger)[0]
    assert slot(r).clearance(p, UP, finger)[0] < 0
    # three radii wide: walls 1.5 r from the centre; the floor, tol away, is the nearest
    assert not slot(3 * r).collides(p, UP, finger)[0]
    assert slot(3 * r).clearance(p, UP, finger)[0] == pytest.approx(finger.shrink)
    # the edge case: walls exactly at r from the centre are 0.05 r outside the shrunk sphere
    assert not slot(2 * r).collides(p, UP, finger)[0]
    assert slot(1.8 * r).collides(p, UP, finger)[0]  # walls at 0.9 r < 0.95 r


def test_capsule_catches_an_overhang_the_sphere_fits_under():
    r = 0.1
    roof = slot(1.0, depth=0.5, ceiling=3 * r)  # a wide slot with a roof 3 r above the contact
    p = np.zeros((1, 3))
    # sphere: top at 2 r, roof at 3 r; capsule of length 2 r: its back end at 3 r, radius past the roof
    assert not roof.collides(p, UP, col.Fingertip(r))[0]
    assert roof.collides(p, UP, col.Fingertip(r, length=2 * r))[0]
    # a short phalanx (length 0.5 r) still fits: back sphere top at 1.5 r + 0.95 r < 3 r
    assert not roof.collides(p, UP, col.Fingertip(r, length=0.5 * r))[0]
    # a tilted approach: capsule axis along the outward normal, rotated, is placed correctly
    tilt = np.array([[-1.0, 0.0, -1.0]]) / np.sqrt(2)  # outward (1, 0, 1)/sqrt2
    # on a floor without roof, the axis goes up and to +x; a wall at x = 0.3 crosses it
    wall = col.ObjectModel(*quads([((0.3, -5, 0), (0.3, 5, 0), (0.3, 5, 5), (0.3, -5, 5))]))
    assert not wall.collides(p, tilt, col.Fingertip(r))[0]  # the tip alone reaches x = 0.07 + 0.095
    assert wall.collides(p, tilt, col.Fingertip(r, length=1.0))[0]  # the axis reaches x = 0.78
    away = np.array([[1.0, 0.0, -1.0]]) / np.sqrt(2)  # outward (-1, 0, 1)/sqrt2: leaning away from the wall
    assert not wall.collides(p, away, col.Fingertip(r, length=1.0))[0]


def test_two_fingertips_closer_than_two_radii_are_rejected():
    r = 0.1
    finger = col.Fingertip(r)
    pts = np.array([[0.0, 0, 0], [0.15, 0, 0], [0.25, 0, 0], [0.5, 0, 0]])
    tips, backs = col.fingertip_segments(pts, np.repeat(UP, 4, axis=0), finger)
    gap = col.pairwise_gap(tips, backs, np.array([[0, 1], [0, 2], [1, 3], [0, 3]]), r)
    # same normal: tip centres are as far apart as the contacts; gap = d - 2 r
    assert gap == pytest.approx([0.15 - 0.2, 0.25 - 0.2, 0.35 - 0.2, 0.5 - 0.2])
    # three contacts: rejected as soon as one pair overlaps
    gap3 = col.pairwise_gap(tips, backs, np.array([[0, 2, 3], [0, 1, 3]]), r)
    assert gap3 == pytest.approx([0.05, -0.05])


def test_capsule_pair_gap_agrees_with_fcl():
    rng = np.random.default_rng(3)
    r, length = 0.1, 0.4
    pts = rng.uniform(-0.3, 0.3, size=(60, 3))
    nrm = rng.normal(size=(60, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    tips, backs = col.fingertip_segments(pts, nrm, col.Fingertip(r, length))
    rows = np.array([(i, j) for i in range(0, 60, 2) for j in range(1, 60, 7)])
    gap = col.pairwise_gap(tips, backs, rows, r)
    model = col.ObjectModel(*quads([((0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0))]))
    poses = model._poses(pts, nrm, col.Fingertip(r, length))
    caps = [fcl.CollisionObject(fcl.Capsule(r, length), pose) for pose in poses]
    hit = np.array([fcl.collide(caps[i], caps[j], fcl.CollisionRequest(), fcl.CollisionResult()) > 0 for i, j in rows])
    clear = np.abs(gap) > 1e-6
    assert clear.sum() > 0.95 * len(rows) and (gap < 0).any() and (gap > 0).any()
    assert np.array_equal(hit[clear], gap[clear] < 0)


def test_sure_verdicts_by_hand():
    rho, step = 0.5, 0.1
    d = np.array([[0.6, 0.7], [0.5, 0.6], [0.6, 0.45], [0.56, 0.56], [0.62, 0.62]])
    decided, hit = col.sure_verdicts(d, rho, step)
    # lower bound (d_0 + d_1 - step) / 2 along the axis piece: 0.6 > 0.5 clear; exactly 0.5 undecided;
    # a sample at 0.45 < 0.5 is a hit; 0.51 and 0.57 are clear
    assert decided.tolist() == [True, False, True, True, True]
    assert hit.tolist() == [False, False, True, False, False]
    decided, hit = col.sure_verdicts(np.array([[0.52, 0.52]]), rho, 0.1)  # bound 0.47: undecided
    assert decided.tolist() == [False] and not hit[0]
    decided, hit = col.sure_verdicts(np.array([[0.5 + 1e-3], [0.5 - 1e-3]]), rho, 0.0)  # a sphere
    assert decided.all() and hit.tolist() == [False, True]


def test_prefilter_gives_fcls_verdicts():
    m = meshmod.prepare(*star(2))
    model = col.ObjectModel(m.vertices, m.faces)
    for finger in [col.Fingertip(0.3), col.Fingertip(0.2, 0.5), col.Fingertip(0.1, 1.0)]:
        fast = model.collides(m.midpoints, m.inward_normals, finger)
        assert model.fcl_queries < len(m.faces)
        exact = model.collides(m.midpoints, m.inward_normals, finger, prefilter=False)
        assert model.fcl_queries == len(m.faces)
        assert fast.any() and not fast.all() and np.array_equal(fast, exact)


def test_filtered_initializer_resamples_overlapping_starts():
    class Inner:
        def __init__(self, answers):
            self.answers, self.calls = answers, 0

        def __call__(self, level, contacts, rng, objective):
            self.calls += 1
            return np.array([self.answers[min(self.calls, len(self.answers)) - 1]])

    class Objective:  # face 1 overlaps face 0 (a stand-in for the fingertip filter)
        @staticmethod
        def grasp_filter(rows):
            return ~np.any(rows == 1, axis=1)

    rng = np.random.default_rng(0)
    inner = Inner([[0, 1, 2], [0, 1, 3], [0, 5, 9]])
    assert col.FilteredInitializer(inner)(None, 3, rng, Objective()).tolist() == [[0, 5, 9]]
    assert inner.calls == 3
    stuck = Inner([[0, 1, 2]])  # deterministic: gives up after one retry instead of looping
    assert col.FilteredInitializer(stuck)(None, 3, rng, Objective()).tolist() == [[0, 1, 2]]
    assert stuck.calls == 2


def test_coarse_rule_by_hand():
    # level-0 faces: two near coarse face 0, three near coarse face 1, none near coarse face 2
    feat0 = np.array([[0, 0, 0, 0, 0, 1], [0.1, 0, 0, 0, 0, 1], [1, 0, 0, 0, 0, 1], [1.1, 0, 0, 0, 0, 1],
                      [1.2, 0, 0, 0, 0, 1]], dtype=float)  # fmt: skip
    coarse = np.array([[0.05, 0, 0, 0, 0, 1], [1.1, 0, 0, 0, 0, 1], [5, 0, 0, 0, 0, 1]], dtype=float)
    ok = np.array([True, False, False, True, True])
    # face 0: half its area feasible (>= 0.5: kept); face 1: 2/3 feasible by count, but weight the
    # infeasible one 4x: 2 / 6 < 0.5; face 2 represents nothing and takes level-0 face 4's verdict
    out = col.coarse_feasible(feat0, ok, np.array([1, 1, 4, 1, 1.0]), coarse)
    assert out.tolist() == [True, False, True]
    out = col.coarse_feasible(feat0, ok, np.ones(5), coarse)
    assert out.tolist() == [True, True, True]
    assert col.coarse_feasible(feat0, ~ok, np.ones(5), coarse).tolist() == [True, False, False]


def test_every_face_of_a_convex_body_takes_any_fingertip():
    # convex: a sphere outside a face's plane never meets the body, whatever its radius
    h = hier.build(meshmod.prepare(*icosphere(3)), steps=2, top_faces=80)
    for r, length in [(0.05, 0.0), (0.8, 0.0), (0.2, 1.0)]:
        feas = col.level_masks(h, col.Fingertip(r, length))
        assert feas.infeasible_per_level == [0] * len(h.levels)


def star(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    """An icosphere with its 12 icosahedron vertices pushed out to twice the radius: 12 spikes."""
    v, f = icosphere(subdivisions)
    v[:12] *= 2.0
    return v, f


def floors(m: meshmod.Mesh) -> np.ndarray:
    """Faces with no spike vertex (spikes are the vertices at normalised distance 1)."""
    spike = np.isclose(np.linalg.norm(m.vertices, axis=1), 1.0)
    return ~spike[m.faces].any(axis=1)


def test_star_floors_between_spikes_reject_a_large_fingertip():
    # icosphere(1): 60 faces climb the spikes, 20 lie flat between three spikes (the floors)
    m = meshmod.prepare(*star(1))
    h = hier.build(m, steps=0)
    assert floors(m).sum() == 20
    # a small finger fits everywhere; one half the object's radius fits on the spikes only; a
    # finger as large as the object fits nowhere
    assert col.level_masks(h, col.Fingertip(0.3)).infeasible_per_level == [0]
    assert np.array_equal(~col.level_masks(h, col.Fingertip(0.5)).allowed[0], floors(m))
    assert col.level_masks(h, col.Fingertip(1.0)).infeasible_per_level == [80]


def test_search_stays_on_faces_a_fingertip_fits():
    m = meshmod.prepare(*star(2))
    h = hier.build(m, steps=1, top_faces=100)
    feas = col.level_masks(h, col.Fingertip(0.3))
    lv0 = h.levels[0]
    assert feas.infeasible_per_level[0] > 0 and not (~feas.allowed[0] & ~floors(m)).any()
    s = multilevel.Strategies(L1(), Centroid(), Adaptive(), col.FilteredInitializer(Random()))
    problem = multilevel.Problem(h, s, allowed=feas.allowed, grasp_filter=feas.grasp_filter)
    model = independent_bvh(lv0.vertices, lv0.faces)
    for seed in range(3):
        start = multilevel.starts_for(problem, 3, seed)[0]
        assert feas.grasp_filter(len(h.levels) - 1, start[None])[0]
        run = multilevel.refine_multilevel(problem, start, seed)
        for rec in run.levels:
            assert feas.allowed[rec.level][np.array(rec.path).reshape(-1)].all()
        check_grasp(model, lv0.midpoints[run.faces], lv0.normals[run.faces], 0.3, feas.finger.shrink)


def independent_bvh(vertices: np.ndarray, faces: np.ndarray) -> fcl.CollisionObject:
    bvh = fcl.BVHModel()
    bvh.beginModel(len(vertices), len(faces))
    bvh.addSubModel(vertices, faces.astype(np.int32))
    bvh.endModel()
    return fcl.CollisionObject(bvh, fcl.Transform())


def check_grasp(model: fcl.CollisionObject, points, inward, radius: float, tol: float) -> None:
    """From the points alone: each shrunk sphere clear of the mesh, the spheres clear of each other."""
    centres = np.asarray(points) - radius * np.asarray(inward)
    for c in centres:
        sphere = fcl.CollisionObject(fcl.Sphere(radius - tol), fcl.Transform(c))
        assert fcl.collide(sphere, model, fcl.CollisionRequest(), fcl.CollisionResult()) == 0
        assert fcl.distance(sphere, model, fcl.DistanceRequest(), fcl.DistanceResult()) > 0
    d = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    assert d[np.triu_indices(len(centres), 1)].min() >= 2 * radius


def test_cli_rejects_a_fingertip_too_large_for_every_face(tmp_path):
    path = tmp_path / "star.off"
    write_off(str(path), *star(1))  # input radius 2 (the spikes): --finger-radius 2 is 1.0 normalised
    runner = CliRunner()
    res = runner.invoke(app, ["run", str(path), "--levels", "0", "--finger-radius", "2.0", "-q"])
    assert res.exit_code == 2
    assert "fits on 0 of 80 faces" in res.output and "--finger-radius" in res.output
    assert len(res.output.strip().splitlines()) == 1
    for bad in (["--finger-radius", "-0.1"], ["--finger-radius", "nan"], ["--finger-length", "-1"]):
        res = runner.invoke(app, ["run", str(path), "--levels", "0", "-q", *bad])
        assert res.exit_code == 2 and bad[0] in res.output and len(res.output.strip().splitlines()) == 1


def test_cli_reports_the_finger_model_and_clearances(tmp_path):
    path = tmp_path / "bean.off"
    write_off(str(path), *bean(2))
    out = tmp_path / "r.json"
    runner = CliRunner()
    res = runner.invoke(
        app,
        [
            "run",
            str(path),
            "--levels",
            "1",
            "--top-faces",
            "100",
            "--finger-radius",
            "0.2",
            "--workers",
            "1",
            "--json",
            str(out),
            "-q",
        ],
    )
    assert res.exit_code == 0, res.output
    doc = json.loads(out.read_text())
    scale = doc["mesh"]["normalization"]["scale"]
    c = doc["collision"]
    assert c["enabled"] and c["finger"]["shape"] == "sphere" and c["finger"]["radius"] == pytest.approx(0.2)
    assert c["finger"]["radius_normalised"] == pytest.approx(0.2 / scale)
    assert len(c["infeasible_faces_per_level"]) == len(doc["mesh"]["faces_per_level"])
    g = doc["grasp"]
    assert len(g["clearance"]) == 3 and min(g["clearance"]) > 0 and g["collision_free"]
    # no contact can be clearer than the tolerance: the contact face itself is that close
    assert max(g["clearance"]) <= c["finger"]["tolerance"] + 1e-9
    res = runner.invoke(
        app, ["run", str(path), "--levels", "1", "--no-collision", "--workers", "1", "--json", str(out), "-q"]
    )
    assert res.exit_code == 0 and json.loads(out.read_text())["collision"] == {"enabled": False}


def shared_run(path, out, *extra: str) -> dict:
    res = CliRunner().invoke(
        app, ["run", str(path), "--levels", "2", "--restarts", "6", "--workers", "1", "--json", str(out), "-q", *extra]
    )
    assert res.exit_code == 0, res.output
    return json.loads(out.read_text())


@pytest.mark.slow
@pytest.mark.shared
@pytest.mark.parametrize("name", ["dinopet.off", "octopus.off"])
def test_final_grasps_on_concave_meshes_pass_an_independent_fcl_check(shared_mesh, tmp_path, name):
    path = shared_mesh(name)
    m = meshmod.load(path)  # the same normalised frame as the reported points
    model = independent_bvh(m.vertices, m.faces)
    r = 0.12  # normalised: large enough that unchecked grasps on the octopus collide (below)
    doc = shared_run(path, tmp_path / "r.json", "--finger-radius", str(r * m.scale))
    finger = doc["collision"]["finger"]
    assert finger["radius_normalised"] == pytest.approx(r)
    tol = finger["tolerance"] / m.scale
    assert doc["collision"]["infeasible_faces_per_level"][0] > 0  # the concave mesh has creases
    assert len(doc["runs"]) == 6
    for run in doc["runs"]:
        g = run["grasp"]
        check_grasp(model, g["points"], g["normals"], r, tol)
        assert g["collision_free"] and min(g["clearance"]) > 0
    if name == "octopus.off":
        # the control: without the checks the same seeds end with fingertips inside tentacles
        doc = shared_run(path, tmp_path / "n.json", "--no-collision")
        failed = 0
        for run in doc["runs"]:
            try:
                check_grasp(model, run["grasp"]["points"], run["grasp"]["normals"], r, tol)
            except AssertionError:
                failed += 1
        assert failed > 0


@pytest.mark.parametrize("finger", [col.Fingertip(0.05), col.Fingertip(0.3), col.Fingertip(0.12, 0.3)])
@pytest.mark.parametrize("shape", ["bean", "star"])
def test_clearances_on_the_local_triangles_equal_the_whole_mesh(shape, finger):
    m = meshmod.prepare(*(bean(3) if shape == "bean" else star(2)))
    h = hier.build(m, steps=0)
    lv0 = h.levels[0]
    full = col.ObjectModel(lv0.vertices, lv0.faces)
    feas = col.level_masks(h, finger, allowed=col.level_masks(h, finger).allowed)  # masks known: no whole model
    rng = np.random.default_rng(5)
    collided = cleared = 0
    for _ in range(25):
        faces = rng.choice(lv0.n_faces, size=3, replace=False)
        p, n = lv0.midpoints[faces], lv0.normals[faces]
        local = feas.local_model(p, n)
        want = full.clearance(p, n, finger)
        assert local is not feas._model and len(local._faces) < lv0.n_faces
        assert np.allclose(local.clearance(p, n, finger), want, rtol=0, atol=1e-12)
        collided, cleared = collided + int((want < 0).sum()), cleared + int((want > 0).sum())
    assert cleared > 0
    if shape == "star" and finger.radius >= 0.3:
        assert collided > 0  # the penetration depths were compared too


@pytest.mark.parametrize("finger", [col.Fingertip(0.05), col.Fingertip(0.3), col.Fingertip(0.12, 0.3)])
def test_collisions_on_the_local_triangles_equal_the_whole_mesh(finger):
    m = meshmod.prepare(*star(2))
    model = col.ObjectModel(m.vertices, m.faces)
    rng = np.random.default_rng(6)
    hits = 0
    for count in (3, 20):  # a loop over few fingertips, a k-d tree for more
        for _ in range(10):
            faces = rng.choice(len(m.faces), size=count, replace=False)
            p, n = m.midpoints[faces], m.inward_normals[faces]
            local = model.local(p, n, finger)
            want = model._fcl_collides(p, n, finger)
            if local is not model:
                assert len(local._faces) < len(m.faces) and not local.built
            assert np.array_equal(local._fcl_collides(p, n, finger), want)
            hits += int(want.sum())
    assert hits > 0 or finger.radius < 0.1
    assert model.built  # the whole mesh's BVH was built for the comparison only
    fresh = col.ObjectModel(m.vertices, m.faces)
    assert np.array_equal(fresh.collides(m.midpoints, m.inward_normals, finger),
                          model.collides(m.midpoints, m.inward_normals, finger, prefilter=False))  # fmt: skip


def test_point_segment_distance_matches_the_segment_distance():
    rng = np.random.default_rng(7)
    pts = rng.normal(size=(500, 3))
    for a, b in [(rng.normal(size=3), rng.normal(size=3)), (np.ones(3), np.ones(3))]:
        want = col.segment_distance(pts, pts, a[None], b[None])
        assert np.allclose(col.point_segment_distance(pts, a, b), want, rtol=0, atol=1e-12)


def _untimed(x):
    """A result document without its timings (anything in seconds) and the worker count."""
    if isinstance(x, dict):
        return {k: _untimed(v) for k, v in x.items() if "second" not in k and k not in ("timings", "workers")}
    return [_untimed(v) for v in x] if isinstance(x, list) else x


def _same_result(a, b):
    assert _untimed(a.doc) == _untimed(b.doc)


@pytest.mark.slow
def test_level0_check_beside_the_hierarchy_gives_the_same_masks_and_result(tmp_path, monkeypatch):
    import graspkit
    from graspkit import api

    path = tmp_path / "bean.off"
    write_off(str(path), *bean(3))
    used = []
    inner = col.Level0Check.result

    def spy(self, level, finger):
        out = inner(self, level, finger)
        used.append(out is not None)
        return out

    monkeypatch.setattr(col.Level0Check, "result", spy)
    monkeypatch.setattr(api, "OVERLAP_FACES", 0)
    common = dict(levels=2, top_faces=100, cache=False, finger_radius=0.05)
    alone = graspkit.synthesize(str(path), workers=1, **common)
    assert used == []  # --workers 1: one process
    beside = graspkit.synthesize(str(path), workers=2, **common)
    assert used == [True]
    _same_result(alone, beside)

    def broken(send, *args):
        send.send(None)
        send.close()

    def dies(send, *args):
        import os

        os._exit(3)

    def hangs(send, *args):
        import time

        time.sleep(60)

    monkeypatch.setattr(col, "LEVEL0_WAIT", 0.5)
    for child in (broken, dies, hangs):  # each time checked in-process instead, to the same result
        monkeypatch.setattr(col, "_level0_child", child)
        fallback = graspkit.synthesize(str(path), workers=2, **common)
        assert used[-1] is False
        _same_result(alone, fallback)


def test_each_reported_grasp_is_annotated_once(tmp_path, monkeypatch):
    import graspkit

    path = tmp_path / "bean.off"
    write_off(str(path), *bean(2))
    calls = []
    inner = col.grasp_report

    def counted(feas, hierarchy, faces, scale):
        calls.append(tuple(faces.tolist()))
        return inner(feas, hierarchy, faces, scale)

    monkeypatch.setattr(col, "grasp_report", counted)
    res = graspkit.synthesize(str(path), levels=1, restarts=2, workers=1, cache=False, finger_radius=0.1)
    grasps = [tuple(np.asarray(r["grasp"]["faces"]).tolist()) for r in res.doc["runs"]]
    assert len(calls) == len(set(calls)) == len(set(grasps))  # doc["grasp"] is runs[0]'s: no second check
    assert res.doc["grasp"] == res.doc["runs"][0]["grasp"] and res.doc["grasp"] is not res.doc["runs"][0]["grasp"]
    assert res.doc["grasp"]["clearance"] is not res.doc["runs"][0]["grasp"]["clearance"]
