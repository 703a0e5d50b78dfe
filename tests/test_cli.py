"""The `graspkit run` command end to end: output, errors, reproducibility."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from graspkit.quality import l1_quality
from graspkit.reachability import centroid_reach
from graspkit.shapes import bean, write_off

FAST = ["--levels", "1", "--top-faces", "120", "--neighborhood", "1"]


def graspkit(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "graspkit", *args], capture_output=True, text=True, cwd=cwd)


@pytest.fixture(scope="module")
def small_mesh(tmp_path_factory):
    path = tmp_path_factory.mktemp("m") / "bean2.off"
    v, f = bean(2)
    write_off(str(path), v * 30.0 + [5.0, 1.0, -2.0], f)
    return path


def test_help_lists_every_option():
    out = graspkit("run", "--help").stdout
    for opt in ["--contacts", "-m", "--mu", "--cone-edges", "--reach", "-r", "--alpha", "--levels", "--top-faces",
                "--neighborhood", "--seed", "--restarts", "--json", "--exhaustive", "--workers"]:  # fmt: skip
        assert opt in out


def test_json_result_is_complete_and_self_consistent(small_mesh, tmp_path):
    out = tmp_path / "r.json"
    res = graspkit("run", str(small_mesh), *FAST, "--seed", "3", "--restarts", "2", "--json", str(out))
    assert res.returncode == 0, res.stderr
    doc = json.loads(out.read_text())
    assert doc["schema"] == "graspkit.result/1"
    assert set(doc["params"]) >= {"contacts", "mu", "cone_edges", "reach", "alpha", "levels", "top_faces",
                                  "neighborhood", "init", "seed", "restarts"}  # fmt: skip
    assert set(doc["timings"]) >= {"load_s", "hierarchy_s", "search_s"}
    assert len(doc["mesh"]["faces_per_level"]) == 2
    assert [r["seed"] for r in sorted(doc["runs"], key=lambda r: r["seed"])] == [3, 4]
    objectives = [r["grasp"]["objective"] for r in doc["runs"]]
    assert objectives == sorted(objectives, reverse=True) and doc["grasp"] == doc["runs"][0]["grasp"]
    g = doc["grasp"]
    p, n = np.array(g["points"]), np.array(g["normals"])
    q = l1_quality(p[None], n[None], np.array(doc["mesh"]["center_of_mass"]))[0]
    assert g["quality"] == pytest.approx(q, abs=1e-9)
    assert g["reachability"] == pytest.approx(centroid_reach(p[None])[0])
    scale, centroid = doc["mesh"]["normalization"]["scale"], np.array(doc["mesh"]["normalization"]["centroid"])
    assert np.allclose(np.array(g["points_input"]), p * scale + centroid)
    # faces index the input file: their centroids are the reported input-frame points
    v = np.loadtxt(small_mesh, skiprows=2, max_rows=162)
    f = np.loadtxt(small_mesh, skiprows=2 + 162, dtype=int)[:, 1:]
    assert np.allclose(v[f[g["faces"]]].mean(axis=1), g["points_input"], atol=1e-9)
    assert sum(r["evaluations"] for r in doc["runs"]) == doc["evaluations"]
    assert g["force_closed"] == (g["quality"] > 0)


def test_same_seed_same_grasp_and_stdout_json(small_mesh):
    a = graspkit("run", str(small_mesh), *FAST, "--seed", "11", "--json", "-", "--quiet")
    b = graspkit("run", str(small_mesh), *FAST, "--seed", "11", "--json", "-", "--quiet")
    assert a.returncode == 0, a.stderr
    assert json.loads(a.stdout)["grasp"]["faces"] == json.loads(b.stdout)["grasp"]["faces"]


def test_default_mesh_is_the_shipped_one():
    res = graspkit("run", *FAST, "--json", "-", "--quiet", cwd="/")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["mesh"]["path"].endswith(os.path.join("graspkit", "data", "bean.off"))


@pytest.mark.parametrize(
    ("name", "content", "problem"),
    [
        ("missing.off", None, "no such file"),
        ("empty.off", "", "empty"),
        ("nan.off", "OFF\n3 1 0\n0 0 nan\n1 0 0\n0 1 0\n3 0 1 2\n", "NaN"),
        ("idx.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n", "out of range"),
        ("garbage.ply", "not a ply\n", "not a valid PLY"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_no_output_file(tmp_path, name, content, problem):
    path = tmp_path / name
    if content is not None:
        path.write_text(content)
    out = tmp_path / "out.json"
    res = graspkit("run", str(path), "--json", str(out))
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and problem in lines[0]
    assert "Traceback" not in res.stderr and not out.exists()


def test_bad_options_are_clear(small_mesh, tmp_path):
    res = graspkit("run", str(small_mesh), "--neighborhood", "9")
    assert res.returncode == 2 and "1..4" in res.stderr
    res = graspkit("run", str(small_mesh), "--quality", "nope")
    assert res.returncode == 2 and "available" in res.stderr and "l1" in res.stderr
    res = graspkit("run", str(small_mesh), "--json", str(tmp_path / "no" / "dir" / "r.json"))
    assert res.returncode == 2 and "does not exist" in res.stderr


@pytest.mark.slow
def test_shared_meshes_give_force_closed_reachable_grasps(shared_mesh, tmp_path):
    """At r = 0.5 most seeds give force-closed reachable grasps, and Q is recomputable from the JSON."""
    for name in ["bunny.off", "dinopet.off"]:
        out = tmp_path / f"{name}.json"
        res = graspkit("run", str(shared_mesh(name)), "--restarts", "10", "--json", str(out), "--quiet")
        assert res.returncode == 0, res.stderr
        doc = json.loads(out.read_text())
        good = [r["grasp"]["force_closed"] and r["grasp"]["reachable"] for r in doc["runs"]]
        assert sum(good) >= 6, (name, good)
        for r in doc["runs"]:
            g = r["grasp"]
            q = l1_quality(
                np.array(g["points"])[None], np.array(g["normals"])[None], np.array(doc["mesh"]["center_of_mass"])
            )
            assert g["quality"] == pytest.approx(q[0], abs=1e-9)
