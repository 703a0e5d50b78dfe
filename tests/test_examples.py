"""Every script in examples/ runs as a user starts it and writes what it says, checked independently."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
from conftest import REPO

from graspkit.quality import l1_quality

EXAMPLES = REPO / "examples"
#: examples another part of the project owns and tests
OTHERS = {"typed_example.py"}


def run_example(name: str, out: Path, *args: str) -> str:
    """Run examples/NAME with OUT as its output directory; its stdout (a failure shows stderr)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), *filter(None, [env.get("PYTHONPATH")])])
    res = subprocess.run([sys.executable, str(EXAMPLES / name), str(out), *args], cwd=out.parent, env=env,
                         capture_output=True, text=True, timeout=900)  # fmt: skip
    assert res.returncode == 0, f"examples/{name} exited {res.returncode}:\n{res.stdout[-2000:]}{res.stderr[-3000:]}"
    return res.stdout


def result(path: Path) -> dict:
    doc = json.loads(path.read_text())
    assert doc["schema"] == "graspkit.result/1"
    return doc


TESTED = {"grasp_trimesh.py", "sweep_friction.py", "custom_metric.py", "dataset_batch.py", "read_results.py",
          "report_for_result.py", "render_headless.py"}  # fmt: skip


def test_every_example_is_tested():
    assert {p.name for p in EXAMPLES.glob("*.py")} - OTHERS == TESTED


def test_grasp_trimesh(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    out = tmp_path / "out"
    run_example("grasp_trimesh.py", out)
    doc = result(out / "capsule.json")
    g = doc["grasp"]
    assert g["force_closed"] and g["reachable"]
    capsule = trimesh.creation.capsule(height=0.10, radius=0.02, count=[24, 24])
    # the contacts are the centroids of the capsule's own triangles, in its metres
    np.testing.assert_allclose(g["points_input"], capsule.triangles_center[g["faces"]], atol=1e-12)


def test_sweep_friction(tmp_path):
    out = tmp_path / "out"
    run_example("sweep_friction.py", out)
    image = matplotlib.image.imread(out / "sweep.png")
    assert image.shape[:2] == (350, 500) and image.std() > 0  # 5 x 3.5 in at 100 dpi, not blank
    with open(out / "sweep.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 8
    for reach in ("0.33", "0.5"):
        q = {float(r["mu"]): float(r["Q"]) for r in rows if r["reach"] == reach}
        assert q[1.0] > q[0.3] >= 0  # more friction, a stronger best grasp (by a wide margin on the bean)
        assert all(float(r["Q"]) > 0 for r in rows if r["reach"] == reach and r["feasible"] == "True")


def test_custom_metric(tmp_path):
    out = tmp_path / "out"
    stdout = run_example("custom_metric.py", out)
    assert "end-l1" in stdout
    doc = result(out / "end_l1.json")
    assert doc["params"]["quality"] == "EndL1"
    g = doc["grasp"]
    points, normals = np.array(g["points"]), np.array(g["normals"])
    q = l1_quality(points[None], normals[None], np.array(doc["mesh"]["center_of_mass"]))[0]
    weight = (0.6 + 0.4 * points[:, 0]).mean()  # the example's weight, written out again (|x| <= 1)
    assert g["quality"] == pytest.approx(q * weight, rel=1e-6, abs=1e-9)


@pytest.mark.slow
def test_dataset_batch(tmp_path):
    out = tmp_path / "out"
    stdout = run_example("dataset_batch.py", out)
    meshes = sorted(p.name for p in (REPO / "meshes").glob("*.off"))
    with open(out / "batch" / "summary.csv") as f:
        rows = list(csv.DictReader(f))
    assert sorted(Path(r["path"]).name for r in rows) == meshes
    status = {Path(r["path"]).stem: r["status"] for r in rows}
    assert status == {"bean": "ok", "box": "ok", "icosphere3": "no-grasp"}, status  # a sphere: no grasp within 0.5
    assert f"second run: {len(meshes)} of {len(meshes)} results reused" in stdout
    docs = {Path(r["path"]).stem: result(out / "batch" / "results" / f"{r['name']}.json") for r in rows}
    assert docs["bean"]["grasp"]["force_closed"] and docs["box"]["grasp"]["force_closed"]
    # on the unit sphere no 3 contacts within reach 0.5 are force-closed: their friction cones
    # (45 degrees at mu = 1) all open into one half-space of forces
    assert docs["icosphere3"]["grasp"]["quality"] == 0.0


def test_read_results(tmp_path):
    out = tmp_path / "out"
    run_example("read_results.py", out)
    with open(out / "runs.csv") as f:
        rows = list(csv.DictReader(f))
    assert sorted({r["file"] for r in rows}) == ["bean.json", "box.json"]
    for name in ("bean.json", "box.json"):
        doc = result(out / "results" / name)
        mine = [r for r in rows if r["file"] == name]
        assert len(mine) == len(doc["runs"]) == 3
        assert [float(r["Q"]) for r in mine] == [run["grasp"]["quality"] for run in doc["runs"]]


@pytest.mark.slow
def test_report_for_result(tmp_path):
    out = tmp_path / "out"
    run_example("report_for_result.py", out)
    files = {p.name for p in (out / "report").iterdir()}
    assert {"index.html", "objective.png", "evaluations.png"} <= files, files
    assert result(out / "bean.json")["runs"]


def test_render_headless(tmp_path):
    out = tmp_path / "out"
    stdout = run_example("render_headless.py", out)
    assert "rendered with" in stdout
    image = matplotlib.image.imread(out / "grasp.png")
    assert image.shape[:2] == (360, 480)
    # the object and the contacts' colours are drawn: many distinct colours, not a blank frame
    assert len(np.unique(image.reshape(-1, image.shape[2])[:, :3], axis=0)) > 50
