"""The baselines of Sec. V-E (best-of-batch sampling) and V-F (fingertip closing)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import cli_in_process

from graspkit import hierarchy, mesh
from graspkit.quality import L1Level, l1_quality, primitive_wrenches
from graspkit.shapes import bean, icosphere, write_off
from graspkit.study import baselines


def graspkit(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "graspkit", *args], capture_output=True, text=True)


@pytest.fixture(scope="module")
def bean_level():
    v, f = bean(2)
    m = mesh.prepare(v, f)
    h = hierarchy.build(m, 0)
    return h.levels[0], h.center


@pytest.fixture(scope="module")
def bean_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("b") / "bean2.off"
    v, f = bean(2)
    write_off(str(path), v * 20.0 + [1.0, 2.0, 3.0], f)
    return path


def reference_reach(points: np.ndarray) -> np.ndarray:
    """Eq. (1) written out: mean distance of the contacts to their centroid."""
    c = points.mean(axis=1, keepdims=True)
    return np.sqrt(((points - c) ** 2).sum(axis=2)).mean(axis=1)


@pytest.mark.parametrize("reach, size", [(0.5, 400), (0.2, 400), (0.12, 200)])
def test_best_of_batch_equals_brute_force(bean_level, reach, size):
    level, center = bean_level
    rows, draws = baselines.draw_reachable(level, 3, reach, size, np.random.default_rng(3))
    assert rows.shape == (size, 3) and draws >= size
    assert np.all(reference_reach(level.midpoints[rows]) <= reach + 1e-12)
    assert np.all(np.sort(rows, axis=1)[:, 1:] != np.sort(rows, axis=1)[:, :-1])
    # brute force, independent of graspkit's evaluators: Q of every grasp from its points and normals
    q = l1_quality(level.midpoints[rows], level.normals[rows], center)
    evaluator = L1Level(primitive_wrenches(level.midpoints, level.normals, center))
    i, best, evaluations = baselines.best_exact(evaluator, rows)
    assert best == pytest.approx(q.max(), abs=1e-12)
    assert i == int(np.argmax(q))
    if q.max() > 0:
        assert evaluations < size  # the bounds pruned some hulls


def test_batch_with_duplicates_and_no_force_closure(bean_level):
    level, center = bean_level
    evaluator = L1Level(primitive_wrenches(level.midpoints, level.normals, center))
    nbr = level.adjacency[0].indices[:2]
    flat = np.array([[0, nbr[0], nbr[1]]] * 3)  # three neighbouring faces: never force-closed
    assert baselines.best_exact(evaluator, flat) == (0, 0.0, 0)
    rows, _ = baselines.draw_reachable(level, 3, 0.6, 50, np.random.default_rng(0))
    rows = np.concatenate([rows, rows[::-1]])  # every face set twice: the first occurrence wins
    q = l1_quality(level.midpoints[rows], level.normals[rows], center)
    i, best, _ = baselines.best_exact(evaluator, rows)
    assert best == pytest.approx(q.max(), abs=1e-12) and i == int(np.argmax(q))


def test_unreachable_bound_fails_fast(bean_level):
    level, _ = bean_level
    with pytest.raises(ValueError, match="reachable"):
        baselines.draw_reachable(level, 3, 0.001, 10, np.random.default_rng(0), chunk=10_000)


def test_draw_counts_are_the_draws_of_the_generator(bean_level):
    level, _ = bean_level
    rows, draws = baselines.draw_reachable(level, 3, 0.3, 100, np.random.default_rng(5), chunk=1000)
    # replay the generator by hand: the batch is the first 100 acceptable draws, in order
    g = np.random.default_rng(5)
    accepted, n = [], 0
    while len(accepted) < 100:
        for row in g.integers(level.n_faces, size=(1000, 3)):
            if len(accepted) == 100:
                break
            n += 1
            if len(set(row.tolist())) == 3 and reference_reach(level.midpoints[row][None])[0] <= 0.3:
                accepted.append(row)
    assert np.array_equal(rows, np.array(accepted)) and draws == n


def test_sample_cli_json_matches_run_shape(bean_file, tmp_path):
    out, ref = tmp_path / "s.json", tmp_path / "r.json"
    p = cli_in_process("sample", str(bean_file), "-n", "300", "--batches", "2", "-r", "0.4", "--json", str(out))
    assert p.returncode == 0, p.stderr
    cli_in_process("run", str(bean_file), "--levels", "1", "--top-faces", "60", "--no-collision", "--json", str(ref))
    doc, run_doc = json.loads(out.read_text()), json.loads(ref.read_text())
    assert set(run_doc) <= set(doc) and set(run_doc["grasp"]) - {"collision"} <= set(doc["grasp"])
    assert len(doc["runs"]) == 2 and doc["runs"][0]["grasp"]["quality"] >= doc["runs"][1]["grasp"]["quality"]
    g = doc["grasp"]
    assert g["reachable"] and g["reachability"] <= 0.4
    assert all(r["sampling"]["reachable"] == 300 and r["sampling"]["draws"] >= 300 for r in doc["runs"])
    # the reported Q is the Q of the reported contacts
    q = l1_quality(np.array(g["points"]), np.array(g["normals"]), np.array(doc["mesh"]["center_of_mass"]))
    assert g["quality"] == pytest.approx(float(q[0]), abs=1e-9)
    # --exhaustive computes every hull: same best grasp
    ex = tmp_path / "e.json"
    cli_in_process(
        "sample", str(bean_file), "-n", "300", "--batches", "2", "-r", "0.4", "--exhaustive", "--json", str(ex)
    )
    assert json.loads(ex.read_text())["grasp"]["faces"] == g["faces"]


def test_bad_input_is_one_line_and_writes_nothing(tmp_path):
    bad = tmp_path / "bad.off"
    bad.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n")
    for cmd in ("sample", "close"):
        out = tmp_path / f"{cmd}.json"
        p = graspkit(cmd, str(bad), "--json", str(out))
        assert p.returncode == 2 and p.stderr.count("\n") == 1 and "bad.off" in p.stderr
        assert "Traceback" not in p.stderr and not out.exists()
    p = graspkit("close", str(bad), "--approach", "sideways")
    assert p.returncode == 2 and "--approach" in p.stderr


def point_triangle_distance(p: np.ndarray, tri: np.ndarray) -> float:
    """Distance from p to a triangle: plane distance if the projection is inside, else to the edges."""
    a, b, c = tri
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n)
    proj = p - np.dot(p - a, n) * n
    signs = [np.dot(np.cross(v1 - v0, proj - v0), n) for v0, v1 in ((a, b), (b, c), (c, a))]
    if min(signs) >= -1e-12:
        return abs(float(np.dot(p - a, n)))

    def seg(u, v):
        t = np.clip(np.dot(p - u, v - u) / np.dot(v - u, v - u), 0, 1)
        return float(np.linalg.norm(p - (u + t * (v - u))))

    return min(seg(a, b), seg(b, c), seg(c, a))


@pytest.mark.parametrize("how", ["normal", "center"])
def test_closing_hits_lie_on_the_mesh_with_the_face_normal(bean_level, how):
    level, center = bean_level
    closer = baselines.Closer(level, center)
    rng = np.random.default_rng(2)
    for _ in range(10):
        start = rng.choice(level.n_faces, 3, replace=False)
        c = closer.close(level.midpoints[start], level.normals[start], how, 0.5, 4.0, start)
        assert c.hit
        for face, p, n, o, d in zip(c.faces, c.points, c.normals, c.origins, c.directions, strict=True):
            tri = level.vertices[level.faces[face]]
            assert point_triangle_distance(p, tri) < 1e-5
            outward = np.cross(tri[1] - tri[0], tri[2] - tri[0])
            assert np.allclose(n, -outward / np.linalg.norm(outward), atol=1e-9)
            assert np.linalg.norm(o - center) > np.linalg.norm(level.vertices - center, axis=1).max()  # outside
            # the hit lies ahead of the fingertip on its approach line
            assert abs(np.linalg.norm(p - o) - np.dot(p - o, d)) < 1e-6
        q = l1_quality(c.points, c.normals, center)[0]
        assert c.quality == pytest.approx(q if q > 1e-7 else 0.0, abs=1e-9)
        assert c.reachability == pytest.approx(reference_reach(c.points[None])[0])


def test_closing_on_a_sphere_lands_where_the_normal_points():
    v, f = icosphere(3)
    m = mesh.prepare(v, f)
    h = hierarchy.build(m, 1, 80)
    top, base = h.levels[-1], h.levels[0]
    closer = baselines.Closer(base, h.center)
    start = np.array([0, 20, 40])
    c = closer.close(top.midpoints[start], top.normals[start], "normal")
    # along the inward normal from outside, a fingertip first meets the sphere near -normal
    expected = -top.normals[start]
    r = np.linalg.norm(base.vertices, axis=1).max()
    assert np.all(np.einsum("ij,ij->i", c.points / np.linalg.norm(c.points, axis=1, keepdims=True), expected) > 0.97)
    assert np.allclose(np.linalg.norm(c.points, axis=1), r, atol=0.03)
    ids, t = closer.cast(np.array([[5.0, 0, 0]]), np.array([[1.0, 0, 0]]))  # pointing away: a miss
    assert ids[0] == -1 and not np.isfinite(t[0])


def test_close_cli_uses_runs_starts(bean_file, tmp_path):
    out, ref = tmp_path / "c.json", tmp_path / "r.json"
    common = ["--levels", "1", "--top-faces", "60", "--init", "kmeans", "-r", "0.33"]
    p = cli_in_process("close", str(bean_file), *common, "--json", str(out))
    assert p.returncode == 0, p.stderr
    cli_in_process("run", str(bean_file), *common, "--no-collision", "--json", str(ref))
    doc, run_doc = json.loads(out.read_text()), json.loads(ref.read_text())
    assert sorted(map(tuple, (r["start_faces"] for r in doc["runs"]))) == sorted(
        map(tuple, (r["start_faces"] for r in run_doc["runs"]))
    )
    assert len(doc["runs"]) == 20
    for r in doc["runs"]:
        g = r["grasp"]
        q = l1_quality(np.array(g["points"]), np.array(g["normals"]), np.array(doc["mesh"]["center_of_mass"]))[0]
        assert g["quality"] == pytest.approx(q if q > 1e-7 else 0.0, abs=1e-9)
        assert g["closing"]["hit"]


def test_draws_keep_to_the_allowed_faces(bean_level):
    """With a mask, every drawn face is allowed and the draws replay the generator on the allowed
    ids; an all-true mask draws exactly what no mask draws; too few allowed faces is a clear error."""
    level, _ = bean_level
    allowed = np.zeros(level.n_faces, dtype=bool)
    allowed[::3] = True
    rows, _ = baselines.draw_reachable(level, 3, 0.6, 300, np.random.default_rng(2), chunk=1000, allowed=allowed)
    assert allowed[rows].all()
    ids = np.flatnonzero(allowed)
    first = ids[np.random.default_rng(2).integers(len(ids), size=(1000, 3))]
    ok = (np.sort(first, axis=1)[:, 1:] != np.sort(first, axis=1)[:, :-1]).all(axis=1)
    ok &= reference_reach(level.midpoints[first]) <= 0.6
    assert np.array_equal(rows[: min(300, int(ok.sum()))], first[ok][:300])
    every = np.ones(level.n_faces, dtype=bool)
    a, da = baselines.draw_reachable(level, 3, 0.5, 200, np.random.default_rng(4), allowed=every)
    b, db = baselines.draw_reachable(level, 3, 0.5, 200, np.random.default_rng(4))
    assert np.array_equal(a, b) and da == db
    two = np.zeros(level.n_faces, dtype=bool)
    two[:2] = True
    with pytest.raises(ValueError, match="cannot place 3 contacts on 2 allowed of"):
        baselines.draw_reachable(level, 3, 0.5, 10, np.random.default_rng(0), allowed=two)
    with pytest.raises(ValueError, match="mask has shape"):
        baselines.draw_reachable(level, 3, 0.5, 10, np.random.default_rng(0), allowed=two[:-1])


def test_the_sample_cli_on_a_hollow_box_keeps_every_batch_off_the_cavity_wall(tmp_path, monkeypatch):
    """`graspkit sample` on a hollow box file (outer half-side 1, cavity half-side 0.7): every
    batch's best grasp has its contacts on the outer shell, judged by the input coordinates the
    JSON reports. Without the mask, 7 of 10 such batches pick a cavity-wall face."""
    from graspkit.shapes import hollow_box

    monkeypatch.setenv("GRASPKIT_CACHE", str(tmp_path / "c"))
    path, out = tmp_path / "hollow.off", tmp_path / "s.json"
    write_off(str(path), *hollow_box(2.0, 0.3, 4))
    p = cli_in_process("sample", str(path), "-n", "1000", "--batches", "6", "-r", "0.8", "--json", str(out))
    assert p.returncode == 0, p.stderr
    runs = json.loads(out.read_text())["runs"]
    assert len(runs) == 6
    for run in runs:
        points = np.array(run["grasp"]["points_input"])
        assert np.allclose(np.abs(points).max(axis=1), 1.0), points
