"""Off-screen reports rendered for real: sizes, coverage, contact pixels, landscape, renderers agree."""

from __future__ import annotations

import colorsys
import importlib.util
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import cli_in_process
from PIL import Image

from graspkit import render as rd
from graspkit import report
from graspkit.shapes import bean, write_off

W, H = 320, 240
HAS_VTK = importlib.util.find_spec("vtk") is not None


@pytest.fixture(scope="module")
def result_file(tmp_path_factory):
    """A real run on a small bean (2 levels, 60 top faces) saved as JSON."""
    d = tmp_path_factory.mktemp("res")
    mesh = d / "bean2.off"
    write_off(str(mesh), *bean(2))
    out = d / "result.json"
    proc = cli_in_process("run", str(mesh), "--levels", "2", "--top-faces", "60", "--workers", "1", "--no-collision",
                          "--json", str(out), "-q")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.fixture(scope="module")
def osmesa_report(result_file, tmp_path_factory):
    if not HAS_VTK:
        pytest.skip("VTK is not installed: pip install 'graspkit[osmesa]'")
    doc = report.load_result(str(result_file))
    _, hierarchy = report.rebuild(doc, str(result_file))
    out = tmp_path_factory.mktemp("rep") / "report"
    rep = report.write(doc, hierarchy, str(out), "osmesa", W, H)
    assert rep.renderer == "osmesa", rep.missing
    return doc, hierarchy, rep


def image(rep: report.Report, name: str) -> np.ndarray:
    return np.asarray(Image.open(os.path.join(rep.directory, name)).convert("RGB"))


def object_mask(img: np.ndarray) -> np.ndarray:
    """Pixels that are not the white background."""
    return img.min(axis=2) < 245


def hue_near(img: np.ndarray, x: float, y: float, color: tuple[float, float, float], radius: int = 7) -> bool:
    """Whether a saturated pixel of `color`'s hue lies within `radius` pixels of (x, y)."""
    want = colorsys.rgb_to_hsv(*color)[0]
    h, w, _ = img.shape
    for yy in range(max(0, int(y) - radius), min(h, int(y) + radius + 1)):
        for xx in range(max(0, int(x) - radius), min(w, int(x) + radius + 1)):
            hh, s, v = colorsys.rgb_to_hsv(*(img[yy, xx] / 255.0))
            if s > 0.45 and v > 0.2 and min(abs(hh - want), 1 - abs(hh - want)) < 0.06:
                return True
    return False


def test_every_file_with_the_requested_size(osmesa_report):
    _, _, rep = osmesa_report
    expected = {f"grasp_{k}.png" for k in (1, 2, 3)} | {"path_1.png", "path_2.png", "hierarchy.png"}
    expected |= {"landscape_1.png", "landscape_2.png", "objective.png", "evaluations.png", "steps.png", "index.html"}
    assert set(rep.files) == expected
    assert sorted(os.listdir(rep.directory)) == sorted(expected)
    for name in expected - {"index.html"}:
        assert Image.open(os.path.join(rep.directory, name)).size == (W, H), name
    page = open(os.path.join(rep.directory, "index.html"), encoding="utf-8").read()
    assert all(f'src="{n}"' in page for n in expected - {"index.html"})
    assert "osmesa" in page and "top_faces" in page


def test_grasp_views_show_the_object_and_each_contact_where_it_projects(osmesa_report):
    doc, hierarchy, rep = osmesa_report
    m = doc["params"]["contacts"]
    seen = np.zeros(m, dtype=bool)
    for k in (1, 2, 3):
        name = f"grasp_{k}.png"
        img = image(rep, name)
        cover = object_mask(img).mean()
        assert 0.08 < cover < 0.8, f"{name}: object covers {cover:.1%} of the image"
        assert img[-1, -1].tolist() == [255, 255, 255]  # white background
        px = rep.cameras[name].project(rep.contacts[name])
        for i in np.flatnonzero(rep.visible[name]):
            assert hue_near(img, px[i, 0], px[i, 1], report.contact_color(i)), (
                f"{name}: contact {i + 1} not at {px[i, :2]}"
            )
            seen[i] = True
    assert seen.all(), "every contact is visible in at least one grasp view"


def test_projection_is_not_trivially_satisfied(osmesa_report):
    """The contact-colour check fails at a wrong pixel: far from the contact there is no such colour."""
    _, _, rep = osmesa_report
    name = next(n for n in ("grasp_1.png", "grasp_2.png", "grasp_3.png") if rep.visible[n].any())
    img = image(rep, name)
    i = int(np.flatnonzero(rep.visible[name])[0])
    x, y, _ = rep.cameras[name].project(rep.contacts[name])[i]
    far = ((x + W / 2) % W, (y + H / 2) % H)
    assert not hue_near(img, far[0], far[1], report.contact_color(i), radius=3)


def test_landscape_colours_change_across_the_object(osmesa_report):
    doc, hierarchy, rep = osmesa_report
    theta = report.landscape(doc, hierarchy, 0)
    assert theta.shape == (hierarchy.levels[0].n_faces,) and np.ptp(theta) > 0.05
    img = image(rep, "landscape_1.png")
    obj = img[object_mask(img)]
    hues = np.array([colorsys.rgb_to_hsv(*(p / 255.0))[0] for p in obj[:: max(1, len(obj) // 3000)]])
    assert np.ptp(np.percentile(hues, [5, 95])) > 0.1, "landscape shows one colour only"
    # the moving contact's own face carries the best theta of the grasp found: the top of the legend
    assert theta[report.final_faces(doc["runs"][0])[0]] >= np.percentile(theta, 90)


def test_hierarchy_and_plots_are_not_blank(osmesa_report):
    _, _, rep = osmesa_report
    for name in ("hierarchy.png", "path_1.png", "objective.png", "evaluations.png", "steps.png"):
        assert 0.01 < object_mask(image(rep, name)).mean() < 0.9, name


def test_rendering_is_deterministic(osmesa_report):
    doc, hierarchy, rep = osmesa_report
    again = report.write(doc, hierarchy, rep.directory + "-again", "osmesa", W, H)
    for name in rep.files:
        with open(os.path.join(rep.directory, name), "rb") as a, open(os.path.join(again.directory, name), "rb") as b:
            assert a.read() == b.read(), name


def test_open3d_and_osmesa_agree(osmesa_report):
    """Both renderers draw the same grasp view with nearly the same object mask and contact pixels."""
    doc, hierarchy, rep = osmesa_report
    name = "grasp_1.png"
    jobs = report.build_jobs(doc, hierarchy, W, H, report.Report("unused"))
    scene, cam = jobs[name][0], jobs[name][1]
    try:
        o3d_img = rd.render_batch("open3d", [(scene, cam)])[0]
    except rd.RenderFailed as exc:
        pytest.skip(f"open3d renderer unavailable here: {exc}")
    vtk_img = rd.render_batch("osmesa", [(scene, cam)])[0]
    a, b = object_mask(o3d_img), object_mask(vtk_img)
    iou = (a & b).sum() / (a | b).sum()
    assert iou > 0.95, f"object masks differ: IoU {iou:.3f}"
    px = cam.project(rep.contacts[name])
    for i in np.flatnonzero(rep.visible[name]):
        assert hue_near(o3d_img, px[i, 0], px[i, 1], report.contact_color(i))


def test_no_renderer_still_writes_plots_and_says_why(result_file, tmp_path, monkeypatch):
    doc = report.load_result(str(result_file))
    _, hierarchy = report.rebuild(doc, str(result_file))

    def broken(name, jobs, timeout=None):
        raise rd.RenderFailed(f"{name}: cannot start (test)")

    monkeypatch.setattr(rd, "render_batch", broken)
    lines: list[str] = []
    rep = report.write(doc, hierarchy, str(tmp_path / "r"), "auto", W, H, lines.append)
    assert rep.renderer is None and sorted(rep.files) == ["evaluations.png", "index.html", "objective.png", "steps.png"]
    assert len(lines) == 1 and "3D images missing" in lines[0] and "libosmesa6" in lines[0] and "open3d" in lines[0]
    assert "3D images missing" in (tmp_path / "r" / "index.html").read_text()


def test_a_crashing_renderer_is_a_message_not_a_crash(monkeypatch):
    """A renderer whose process dies (here: killed by a signal) is reported, graspkit goes on."""
    monkeypatch.setattr(rd, "available", lambda: {"boom": "os:abort"})
    cam = report.camera_for(np.array([0.0, 0.0, 1.0]), 64, 64)
    with pytest.raises(rd.RenderFailed, match="boom"):
        rd.render_batch("boom", [(rd.Scene(), cam)])


def _windows(log) -> list[tuple[float, float]]:
    return sorted(tuple(map(float, f.read_text().split())) for f in log.glob("*.txt"))


def test_frames_rendered_side_by_side_come_back_in_order(monkeypatch, tmp_path):
    """A renderer with one frame per process renders in several children at once (the first two
    frames wait for each other, which children run one after another never could); the images come
    back in the jobs' order, the same as one child after another gives them."""
    monkeypatch.setattr(rd, "available", lambda: {"flat": "flat_renderer:Flat"})
    here = os.path.dirname(os.path.abspath(__file__))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in (here, os.environ.get("PYTHONPATH")) if p))
    cube = rd.Geometry(np.zeros((3, 3)), np.array([[0, 1, 2]]), np.ones((3, 3)), np.ones((3, 3)))
    jobs = [(rd.Scene([cube] * k), report.camera_for(np.array([0.0, 0.0, 1.0]), 8 + k, 6)) for k in range(4)]
    (together := tmp_path / "together").mkdir()
    monkeypatch.setenv("FLAT_RENDER_LOG", str(together))
    monkeypatch.setenv("FLAT_RENDER_MEET", "2")
    side_by_side = rd.render_batch("flat", jobs, workers=2)
    (alone := tmp_path / "alone").mkdir()
    monkeypatch.setenv("FLAT_RENDER_LOG", str(alone))
    monkeypatch.delenv("FLAT_RENDER_MEET")
    one_by_one = rd.render_batch("flat", jobs, workers=1)
    w = _windows(together)
    assert len(w) == 4 and any(b[0] < a[1] for a, b in zip(w, w[1:], strict=False))
    w = _windows(alone)
    assert len(w) == 4 and all(b[0] >= a[1] for a, b in zip(w, w[1:], strict=False))
    assert [im.shape for im in side_by_side] == [(6, 8 + k, 3) for k in range(4)]
    assert [int(im[0, 0, 0]) for im in side_by_side] == list(range(4))
    assert all(np.array_equal(a, b) for a, b in zip(side_by_side, one_by_one, strict=True))


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "graspkit", *args], capture_output=True, text=True, timeout=300)


def test_cli_bad_inputs_are_one_line_errors_with_no_output(result_file, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    out = tmp_path / "out"
    for args, needle in [
        (["report", str(bad), "--out", str(out)], "bad.json: not valid JSON"),
        (["report", str(tmp_path / "missing.json"), "--out", str(out)], "missing.json: no such file"),
        (["report", str(result_file), "--out", str(out), "--renderer", "nope"], "unknown renderer 'nope'"),
        (["report", str(result_file), "--out", str(tmp_path / "no" / "dir")], "parent directory does not exist"),
    ]:
        proc = cli(*args)
        assert proc.returncode == 2, (args, proc.stderr)
        err = proc.stderr.strip().splitlines()
        assert len(err) == 1 and needle in err[0] and "Traceback" not in proc.stderr, proc.stderr
        assert not out.exists()
    moved = json.loads(result_file.read_text())
    moved["mesh"]["path"] = str(tmp_path / "gone.off")
    (tmp_path / "moved.json").write_text(json.dumps(moved))
    proc = cli("report", str(tmp_path / "moved.json"), "--out", str(out))
    assert proc.returncode == 2 and "moved.json: its mesh" in proc.stderr and "gone.off" in proc.stderr
    assert not out.exists() and not [p for p in os.listdir(tmp_path) if p.startswith(".graspkit-report")]


@pytest.mark.skipif(not HAS_VTK, reason="VTK is not installed: pip install 'graspkit[osmesa]'")
def test_cli_run_with_report(tmp_path):
    mesh = tmp_path / "b.off"
    write_off(str(mesh), *bean(2))
    proc = cli("run", str(mesh), "--levels", "1", "--top-faces", "100", "--workers", "1", "--no-collision",
               "--report", str(tmp_path / "rep"), "--renderer", "osmesa", "--width", "200", "--height", "160")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "with the osmesa renderer" in proc.stderr
    assert Image.open(tmp_path / "rep" / "grasp_1.png").size == (200, 160)
    assert (tmp_path / "rep" / "index.html").exists()


def test_publish_swaps_an_existing_report_whole_and_refuses_other_files(tmp_path):
    from graspkit.errors import GraspkitError
    from graspkit.report import publish

    out = tmp_path / "rep"
    out.mkdir()
    (out / "grasp_1.png").write_text("old image")
    (out / "index.html").write_text("<title>graspkit report: old</title>")
    new = tmp_path / ".graspkit-report-x"
    new.mkdir()
    (new / "grasp_1.png").write_text("new image")
    (new / "index.html").write_text("new index")
    publish(str(new), str(out), ["grasp_1.png", "index.html"])
    assert (out / "grasp_1.png").read_text() == "new image" and (out / "index.html").read_text() == "new index"
    assert sorted(p.name for p in new.iterdir()) == ["grasp_1.png", "index.html"]  # the old report, for cleanup
    assert (new / "grasp_1.png").read_text() == "old image"
    (out / "notes.txt").write_text("the user's own file")
    with pytest.raises(GraspkitError, match=r"notes\.txt"):
        publish(str(new), str(out), ["grasp_1.png", "index.html"])
    assert (out / "notes.txt").read_text() == "the user's own file" and (out / "grasp_1.png").read_text() == "new image"


def test_stale_report_folders_of_dead_processes_are_removed(tmp_path):
    import subprocess

    from graspkit.report import remove_stale

    dead = subprocess.Popen(["true"])
    dead.wait()
    stale = tmp_path / f".graspkit-report-{dead.pid}-abc"
    alive = tmp_path / f".graspkit-report-{os.getpid()}-def"
    other = tmp_path / ".graspkit-report-notapid"
    for d in (stale, alive, other):
        d.mkdir()
    remove_stale(str(tmp_path))
    assert not stale.exists() and alive.exists() and other.exists()


def test_search_path_tracks_mark_the_jumps_of_a_kicked_run(tmp_path):
    """A kicked run's level-0 path holds jumps (a kick's start); the path figure's tracks flag
    exactly those waypoints, so no tube is drawn across them."""
    from graspkit import api
    from graspkit.report.figures import tracks

    mesh = tmp_path / "bean3.off"
    write_off(str(mesh), *bean(3))
    settings = api.Settings(levels=2, top_faces=60, fingertip=False, reach=0.25, cache=False)
    for seed in range(6):
        res = api.synthesize(str(mesh), settings.replace(seed=seed))
        run = res.doc["runs"][0]
        level0 = min(run["levels"], key=lambda lv: lv["level"])
        if level0["jumps"]:
            break
    else:
        pytest.fail("no kicked run among 6 seeds")
    tr = tracks(res.doc, res.hierarchy)
    offset = sum(len(lv["path"]) for lv in run["levels"] if lv["level"] > 0)
    for _, _, levels, jumped in tr:
        assert np.flatnonzero(jumped).tolist() == [offset + j for j in level0["jumps"]]
        assert (levels[jumped] == 0).all()
