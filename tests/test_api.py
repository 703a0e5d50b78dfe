"""The Python facade: every mesh source, settings, results, strategy objects (the README's examples run in test_docs)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import cli_in_process

import graspkit
from graspkit import api
from graspkit.errors import GraspkitError
from graspkit.plugin import registry
from graspkit.settings import Settings
from graspkit.shapes import bean, write_off

FAST = {"levels": 2, "fingertip": False, "beam": 1}


@pytest.fixture(scope="module")
def bean_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("api") / "bean.off"
    write_off(str(path), *bean(3))
    return path


def test_every_mesh_source_gives_the_same_grasp(bean_file):
    import open3d as o3d

    vertices, faces = bean(3)
    from_file = graspkit.synthesize(bean_file, **FAST)
    from_arrays = graspkit.synthesize((vertices, faces), **FAST)
    o3d_mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(faces))
    from_o3d = graspkit.synthesize(o3d_mesh, **FAST)

    class TrimeshLike:  # trimesh.Trimesh's attribute names; a real trimesh is tested below when installed
        def __init__(self, v, f):
            self.vertices, self.faces = v, f

    from_trimesh_like = graspkit.synthesize(TrimeshLike(vertices, faces), **FAST)
    from_mesh = graspkit.synthesize(graspkit.load(bean_file), **FAST)
    want = from_file.grasp
    for other in (from_arrays, from_o3d, from_trimesh_like, from_mesh):
        assert np.array_equal(other.grasp.faces, want.faces)
        assert other.grasp.quality == pytest.approx(want.quality, abs=1e-12)
        assert np.allclose(other.grasp.points_input, want.points_input)
    assert from_arrays.doc["mesh"]["path"] == "<arrays>"


def test_a_real_trimesh(bean_file):
    trimesh = pytest.importorskip("trimesh", reason="trimesh is optional and not installed")
    vertices, faces = bean(3)
    got = graspkit.synthesize(trimesh.Trimesh(vertices, faces, process=False), **FAST)
    assert np.array_equal(got.grasp.faces, graspkit.synthesize(bean_file, **FAST).grasp.faces)


@pytest.mark.parametrize(
    ("source", "words"),
    [
        ((np.zeros((4, 2)), np.zeros((1, 3), int)), "(V, 3)"),
        ((np.eye(3), np.array([[0, 1, 5]])), "face indices"),
        ((np.eye(3), np.array([[0.0, 1.0, 2.0]])), "integer"),
        (42, "cannot read a mesh from a int"),
        ((np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.0]]), np.array([[0, 1, 2]])), "non-zero area"),
    ],
)
def test_bad_in_memory_meshes_are_one_line_errors(source, words):
    with pytest.raises(GraspkitError) as err:
        graspkit.load(source, name="scan-17")
    assert words in str(err.value) and "\n" not in str(err.value)
    assert str(err.value).startswith("scan-17: ")


def test_the_cli_is_a_thin_caller_of_the_facade(bean_file, tmp_path):
    out = tmp_path / "cli.json"
    argv = ["run", str(bean_file), "--levels", "2", "--no-collision", "--beam", "1", "--restarts", "2", "-q"]
    proc = cli_in_process(*argv, "--json", str(out))
    assert proc.returncode == 0, proc.stderr
    cli_doc = json.loads(out.read_text())
    lib = graspkit.synthesize(bean_file, restarts=2, **FAST).doc
    for key in ("schema", "mesh", "params", "grasp", "runs", "evaluations", "collision"):
        if key == "runs":
            strip = [{k: v for k, v in r.items() if k != "levels"} for r in cli_doc[key]]
            assert strip == [{k: v for k, v in r.items() if k != "levels"} for r in lib[key]]
        else:
            assert cli_doc[key] == lib[key], key
    assert set(cli_doc["timings"]) == set(lib["timings"])


def test_settings_are_the_one_source_of_parameters(bean_file):
    s = Settings(contacts=4, mu=0.7, reach=0.6, restarts=2, seed=5, **FAST)
    res = graspkit.synthesize(bean_file, s)
    assert res.settings is s
    back = Settings.from_result(res.doc)
    for name in ("contacts", "mu", "reach", "restarts", "seed", "levels", "beam", "objective", "fingertip"):
        assert getattr(back, name) == getattr(s, name), name
    assert res.doc["params"] == back.params(res.doc["params"]["options"])
    with pytest.raises(GraspkitError, match="^alpha: "):  # Python names the keyword, the CLI its flag
        Settings(alpha=float("inf")).check()
    with pytest.raises(GraspkitError, match="^contacts: "):
        Settings(contacts=1).check()
    with pytest.raises(GraspkitError, match="unknown setting"):
        Settings().replace(bogus=1)
    with pytest.raises(GraspkitError, match="^objective: "):
        graspkit.synthesize(bean_file, objective="best")


def test_results_round_trip_through_json(bean_file, tmp_path):
    res = graspkit.synthesize(bean_file, restarts=3, **FAST)
    path = tmp_path / "r.json"
    text = res.to_json(path)
    assert json.loads(text) == json.loads(path.read_text()) == res.doc
    back = graspkit.Result.from_json(path)
    assert back.doc == res.doc
    assert [r.seed for r in back.runs] == [r["seed"] for r in res.doc["runs"]]
    g = back.grasp
    assert isinstance(g.points, np.ndarray) and g.points.shape == (3, 3) and g.faces.dtype == np.int64
    assert g.quality == res.doc["grasp"]["quality"] and g.feasible == (g.force_closed and g.reachable)
    # points_input is the documented map of the normalised points
    scale, centroid = res.doc["mesh"]["normalization"]["scale"], res.doc["mesh"]["normalization"]["centroid"]
    assert np.allclose(g.points * scale + np.asarray(centroid), g.points_input)


def test_strategies_can_be_objects_or_registered_in_process(bean_file):
    from graspkit.neighborhood import Ring
    from graspkit.quality import L1

    by_name = graspkit.synthesize(bean_file, mu=0.5, neighborhood="2", **FAST)
    by_object = graspkit.synthesize(bean_file, quality=L1(mu=0.5), neighborhood=Ring(2), **FAST)
    assert np.array_equal(by_name.grasp.faces, by_object.grasp.faces)
    assert by_object.doc["params"]["quality"] == "L1"

    class Farthest:
        """Largest contact distance from the origin."""

        def __call__(self, points):
            return np.linalg.norm(points, axis=2).max(axis=1)

    graspkit.register("reachability", "farthest-test", Farthest)
    try:
        res = graspkit.synthesize(bean_file, reachability="farthest-test", **FAST)
        assert res.grasp.reachability == pytest.approx(float(np.linalg.norm(res.grasp.points, axis=1).max()))
        entry = registry.entries("reachability")["farthest-test"]
        assert entry.distribution == registry.IN_PROCESS and entry.problem is None
        assert any("farthest-test" in line for line in registry.listing())
    finally:
        graspkit.plugin.unregister("reachability", "farthest-test")
    assert "farthest-test" not in registry.entries("reachability")
    with pytest.raises(GraspkitError, match="graspkit's own"):
        graspkit.register("quality", "l1", Farthest)
    with pytest.raises(GraspkitError, match="interface"):
        graspkit.register("quality", "broken-test", lambda: 3)
    with pytest.raises(GraspkitError, match="^quality: "):  # the keyword; the CLI names --quality
        graspkit.synthesize(bean_file, quality=object(), **FAST)


def test_progress_and_log(bean_file):
    seen, lines = [], []
    graspkit.synthesize(bean_file, restarts=3, progress=lambda d, t, r: seen.append((d, t, r.seed)),
                        log=lines.append, **FAST)  # fmt: skip
    assert seen == [(1, 3, 0), (2, 3, 1), (3, 3, 2)]
    assert any("faces per level; 3 run(s)" in line for line in lines)


def test_import_graspkit_is_light():
    code = (
        "import sys, graspkit, graspkit.cli; print(sorted(m for m in ('numpy', 'open3d', 'scipy') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
    assert api.synthesize is graspkit.synthesize
