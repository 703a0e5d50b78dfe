"""`graspkit view`: the view logic without a window, and the real window under Xvfb.

The window tests start one `xvfb-run` child that opens the viewer on a saved result and drives it
through its own methods (the ones the widgets call: level slider, run list, path player, a pick
at a pixel as a Ctrl+click does, climb, run, save), writing what it saw to JSON; the tests below
check those observations against graspkit's own functions.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import cli_in_process

from graspkit import render as rd
from graspkit import report
from graspkit.quality import FORCE_CLOSURE_TOL, l1_quality
from graspkit.reachability import centroid_reach, objective
from graspkit.viewer import display_problem
from graspkit.viewer import scene as sc
from graspkit.viewer.session import Session
from graspkit.viewer.state import Viewer, panel_text, path_steps, run_items

REPO = Path(__file__).resolve().parent.parent
BEAN = REPO / "meshes" / "bean.off"
XVFB = shutil.which("xvfb-run")
needs_xvfb = pytest.mark.skipif(XVFB is None, reason="xvfb-run is not installed (apt-get install xvfb)")


def graspkit(*args: str, env: dict[str, str] | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "graspkit", *args], capture_output=True, text=True, env=env, timeout=timeout
    )


def under_xvfb(*cmd: str, timeout: float = 150) -> subprocess.CompletedProcess:
    """Run a command on a fresh virtual display."""
    assert XVFB is not None
    return subprocess.run(
        [XVFB, "-a", "-s", "-screen 0 1600x1000x24", *cmd], capture_output=True, text=True, timeout=timeout
    )


@pytest.fixture(scope="module")
def result_json(tmp_path_factory) -> Path:
    """The shipped bean, 2 coarsening steps, 2 restarts, no fingertip check, saved as JSON."""
    out = tmp_path_factory.mktemp("view") / "bean.json"
    res = cli_in_process(
        "run",
        str(BEAN),
        "--levels",
        "2",
        "--restarts",
        "2",
        "--workers",
        "1",
        "--no-collision",
        "--json",
        str(out),
        "-q",
    )
    assert res.returncode == 0, res.stderr
    return out


@pytest.fixture(scope="module")
def session(result_json) -> Session:
    return Session.open(str(result_json))


@pytest.fixture
def viewer(session) -> Viewer:
    return Viewer(session)


# --------------------------------------------------------------------------- view logic, no window


def test_settings_come_from_the_result(session, result_json):
    doc = json.loads(result_json.read_text())
    s = session.settings
    assert (s.contacts, s.mu, s.reach, s.restarts, s.fingertip) == (3, 1.0, 0.5, 2, False)
    assert session.hierarchy.faces_per_level == doc["mesh"]["faces_per_level"]
    assert len(session.hierarchy.levels) == 3


def test_level_shows_that_levels_end_faces(viewer, session):
    doc = session.doc
    for i, run in enumerate(doc["runs"]):
        viewer.set_run(i)
        for rec in run["levels"]:
            viewer.set_level(rec["level"])
            assert viewer.faces.tolist() == rec["end_faces"]
            assert viewer.steps[viewer.step] == (rec["level"], len(rec["path"]) - 1)
            n = session.hierarchy.levels[rec["level"]].n_faces
            assert panel_text(viewer)["level"] == f"level {rec['level']} of 2: {n} faces"
            assert sc.parts(viewer)[0].geometry[0].triangles.shape == (n, 3)  # the level's own mesh
    assert run_items(viewer)[0].startswith("1. seed ")


def test_path_steps_walk_every_levels_path_coarse_to_fine(viewer, session):
    run = session.doc["runs"][0]
    expected = [(rec["level"], g) for rec in sorted(run["levels"], key=lambda r: -r["level"]) for g in rec["path"]]
    assert len(path_steps(run)) == len(expected)
    viewer.set_step(0)
    assert not viewer.prev_step()
    seen = [(viewer.level, viewer.faces.tolist())]
    while viewer.next_step():
        seen.append((viewer.level, viewer.faces.tolist()))
    assert seen == expected
    assert panel_text(viewer)["step"].startswith(f"step {len(expected)}/{len(expected)}: level 0")


def test_moving_a_contact_rescores_with_the_search_code(viewer, session):
    viewer.set_level(0)
    level = session.hierarchy.levels[0]
    before = viewer.faces.copy()
    for face in (17, 2500, 4999):
        viewer.select_contact(1)
        assert viewer.move_contact(face)
        faces = viewer.faces
        assert faces[1] == face and faces[0] == before[0] and faces[2] == before[2]
        st = viewer.status()
        p, n = level.midpoints[faces][None], level.normals[faces][None]
        q = l1_quality(p, n, session.hierarchy.center, 1.0, 8)[0]
        r = centroid_reach(p)[0]
        assert st.quality == q  # exactly: the same function on the same contacts
        assert st.reachability == r
        assert st.objective == pytest.approx(float(objective(q, r, 0.5, 4.0)), abs=0)
        assert st.force_closed == (q > FORCE_CLOSURE_TOL) and st.reachable == (r <= 0.5)
        assert st.collision_free is None
        text = panel_text(viewer)
        assert text["q"] == f"Q {q:.4f}" and text["r"] == f"R {r:.3f} (bound 0.5)"
        assert text["faces"].endswith("(edited)")
    assert not viewer.move_contact(int(viewer.faces[0]))  # another contact holds it
    assert "already holds contact c1" in viewer.message
    assert not viewer.move_contact(level.n_faces)
    viewer.set_level(0)  # switching level drops the edit
    assert viewer.faces.tolist() == before.tolist() and not viewer.edited


def test_fingertip_flag_follows_the_fingertip_check(result_json):
    s = Session.open(str(result_json), overrides={"fingertip": True})
    v = Viewer(s)
    assert v.status().collision_free is True  # the bean is convex enough for the default fingertip
    feas = s.feasibility()
    v.set_level(1)
    faces = v.faces
    assert v.status().collision_free == bool(feas.allowed[1][faces].all() and feas.grasp_filter(1, faces[None])[0])
    v.set_level(0)
    # two contacts on neighbouring faces: the fingertips overlap
    level = s.hierarchy.levels[0]
    f0 = int(v.faces[0])
    neighbour = int(level.adjacency.indices[level.adjacency.indptr[f0]])
    v.select_contact(1)
    assert v.move_contact(neighbour)
    assert v.status().collision_free is False
    names = [p.name for p in sc.parts(v)]
    assert "fingertips" in names


def test_climb_from_an_edited_grasp_is_the_search_hill_climb(viewer, session):
    from graspkit.search import hill_climb

    viewer.set_level(1)
    viewer.select_contact(0)
    assert viewer.move_contact(3)
    start = viewer.faces.copy()
    climb = session.climb(1, start)
    problem = session.problem()
    direct = hill_climb(problem.objective(1), problem.strategies.neighborhood, start)
    assert climb.faces.tolist() == direct.faces.tolist() and climb.path == direct.path
    theta0 = viewer.status().objective
    viewer.apply_climb(climb, 1, start)
    assert viewer.faces.tolist() == direct.faces.tolist()
    assert viewer.status().objective >= theta0
    assert viewer.trail()[-len(direct.path) :] == direct.path


def test_shown_grasp_saves_as_a_result(viewer, session, tmp_path):
    from graspkit import result

    viewer.set_level(1)
    viewer.select_contact(2)
    assert viewer.move_contact(11)
    doc = viewer.shown_document()
    target = tmp_path / "shown.json"
    result.write_json(doc, str(target))
    back = report.load_result(str(target))  # what `graspkit report` accepts
    assert back["schema"] == "graspkit.result/1" and len(back["runs"]) == 1
    run = back["runs"][0]
    assert [lv["level"] for lv in run["levels"]] == [2, 1, 0]
    assert run["levels"][1]["end_faces"] == viewer.faces.tolist()
    assert run["levels"][1]["path"][-1] == viewer.faces.tolist()
    g = back["grasp"]
    level0 = session.hierarchy.levels[0]
    faces0 = np.asarray(run["levels"][2]["end_faces"])
    assert (
        g["quality"]
        == l1_quality(level0.midpoints[faces0][None], level0.normals[faces0][None], session.hierarchy.center)[0]
    )
    assert back["viewer"]["edited"] and back["viewer"]["extended_from_level"] == 1


def test_scene_uses_the_report_glyphs_and_colours(viewer):
    viewer.set_level(0)
    parts = {p.name: p for p in sc.parts(viewer)}
    assert set(parts) == {"object", "contacts", "com"}
    assert np.allclose(parts["object"].geometry[0].colors, report.OBJECT_GREY)
    colours = np.unique(np.round(np.vstack([g.colors for g in parts["contacts"].geometry]), 4), axis=0)
    for i in range(3):
        c = report.contact_color(i)
        for tone in (c, report.shade(c, 0.45, 0.0), report.shade(c, 0.35)):  # marker, arrow, cone
            assert np.isclose(colours, np.round(tone, 4)).all(axis=1).any()
    labels = [text for _, text, _ in sc.labels(viewer)]
    assert labels == ["c1", "c2", "c3"]  # the centre of mass is inside the opaque object: no label
    assert [text for _, text, _ in sc.labels(viewer, xray=True)] == ["c1", "c2", "c3", "centre of mass"]


def test_a_moved_contact_starts_a_new_trail(viewer, session):
    viewer.set_step(len(viewer.steps) - 1)
    level = session.hierarchy.levels[viewer.level]
    assert len(viewer.trail()) >= 1
    faces = viewer.faces.copy()
    face = next(int(f) for f in level.adjacency[int(faces[0])].indices if int(f) not in faces)
    assert viewer.move_contact(face, 0)
    assert viewer.trail() == [viewer.faces.tolist()]  # the jump is no track, the old path is gone
    assert [t for _, t, _ in sc.labels(viewer)] == ["c1", "c2", "c3"]
    assert len(sc.trail_geometry(viewer)) == 0  # one grasp: no tube, no spheres


def gl_matrices(cam: rd.Camera) -> tuple[np.ndarray, np.ndarray]:
    """OpenGL-style view and projection matrices of a report camera (what Open3D's camera returns)."""
    right, up, forward = cam.basis()
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = right, up, -forward
    view[:3, 3] = -view[:3, :3] @ np.asarray(cam.eye, float)
    f = 1.0 / np.tan(np.radians(cam.fov) / 2)
    n, fa = cam.near, cam.far
    proj = np.array(
        [
            [f * cam.height / cam.width, 0, 0, 0],
            [0, f, 0, 0],
            [0, 0, (fa + n) / (n - fa), 2 * fa * n / (n - fa)],
            [0, 0, -1, 0],
        ]
    )
    return view, proj


def test_projection_and_picking_agree_with_the_report_camera(viewer, session):
    viewer.set_level(0)
    cam = sc.initial_camera(viewer, 640, 480)
    view, proj = gl_matrices(cam)
    pts, inward = sc.contact_points(viewer)
    assert np.allclose(sc.project(pts, view, proj, 640, 480)[:, :2], cam.project(pts)[:, :2])
    # the initial view sees every contact of this grasp, and a pick on a contact's pixel finds its face
    eye = cam.eye
    assert not report.occluded(
        pts - 0.2 * inward, eye, session.hierarchy.levels[0].vertices, session.hierarchy.levels[0].faces
    ).any()
    picker = sc.Picker(viewer)
    i = int(np.argmax(np.einsum("ij,ij->i", -inward, eye - pts)))  # the contact facing the camera best
    x, y, _ = sc.project(pts[i : i + 1], view, proj, 640, 480)[0]
    origin, direction = sc.pixel_ray(x, y, view, proj, 640, 480)
    assert np.allclose(origin, eye)
    assert np.allclose(direction, (pts[i] - eye) / np.linalg.norm(pts[i] - eye))
    assert picker.pick(x, y, view, proj, 640, 480) == int(viewer.faces[i])
    assert picker.pick(1, 1, view, proj, 640, 480) is None  # a corner: background


def test_display_problem_without_a_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    assert "no display" in display_problem()
    monkeypatch.setenv("DISPLAY", ":4095")  # nothing listens there
    assert "cannot connect" in display_problem()


def test_no_display_is_one_line_and_exit_2():
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    res = graspkit("view", str(BEAN), env=env, timeout=60)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("graspkit: error: ") and "no display" in lines[0]
    assert "graspkit run --report DIR" in lines[0] and "xvfb-run" in lines[0]
    assert "Traceback" not in res.stderr


# --------------------------------------------------------------------------- the real window


DRIVER = textwrap.dedent(
    """
    import json, sys, time, traceback
    import numpy as np
    from graspkit.neighborhood import ring
    from graspkit.viewer import scene as sc
    from graspkit.viewer.session import Session
    from graspkit.viewer.state import Viewer
    from graspkit.viewer.window import open_window

    result, out = sys.argv[1], sys.argv[2]
    obs = {}
    viewer = Viewer(Session.open(result))
    win = open_window(viewer, 1100, 760, "test")

    def snap(key):
        box = {}
        win.capture(lambda img: box.setdefault("img", img))
        return box

    def script():
        try:
            yield 3
            box = snap("start")
            yield lambda: "img" in box
            view, proj, w, h = win.camera_matrices()
            np.save(out + ".start.npy", box["img"])
            pts, inward = sc.contact_points(viewer)
            obs["start"] = {"view": view.tolist(), "proj": proj.tolist(), "size": [w, h],
                            "faces": viewer.faces.tolist(), "texts": win.texts(), "shown": win.shown}

            win.set_level(1)
            box = snap("level1")
            yield lambda: "img" in box
            obs["level1"] = {"level": viewer.level, "faces": viewer.faces.tolist(), "texts": win.texts(),
                             "shown": win.shown, "slider": win.level_slider.int_value}
            win.select_run(1)
            obs["run1"] = {"run": viewer.run_index, "faces": viewer.faces.tolist(), "texts": win.texts(),
                           "selected": win.run_list.selected_index}
            win.step(-1)
            obs["step"] = {"step": viewer.step, "level": viewer.level, "faces": viewer.faces.tolist(),
                           "texts": win.texts()}
            win.select_run(0)
            win.go_step(0)
            win.play_interval = 0.05
            win.toggle_play()
            played = []
            while win.playing:
                played.append(viewer.step)
                yield
            obs["play"] = {"played": played, "end": viewer.step, "steps": len(viewer.steps),
                           "button": win.play_button.text, "texts": win.texts()}
            win.set_level(0)
            yield 2
            # Ctrl+click on a face near the contact that faces the camera best (it stays force-closed)
            view, proj, w, h = win.camera_matrices()
            eye = np.linalg.inv(view)[:3, 3]
            level = viewer.session.hierarchy.levels[0]
            facing = lambda f: np.einsum("ij,ij->i", -level.normals[f], eye - level.midpoints[f])
            faces = viewer.faces
            c = int(np.argmax(facing(faces)))
            near = ring(level.adjacency, int(faces[c]), 2)
            near = near[~np.isin(near, faces)]
            target = int(near[np.argmax(facing(near))])
            x, y, _ = sc.project(level.midpoints[[target]], view, proj, w, h)[0]
            win.select_contact(c)
            face = win.pick_pixel(x, y)
            st = viewer.status()
            obs["pick"] = {"pixel": [x, y], "view": view.tolist(), "proj": proj.tolist(), "size": [w, h],
                           "contact": c, "target": target, "face": face, "faces": viewer.faces.tolist(),
                           "quality": st.quality,
                           "reachability": st.reachability, "texts": win.texts()}

            start = viewer.faces.tolist()
            assert win.climb()
            yield lambda: win.job is None
            obs["climb"] = {"start": start, "faces": viewer.faces.tolist(), "texts": win.texts()}

            win.set_settings(restarts=2, seed=7)
            t0, k0 = time.monotonic(), win.ticks
            assert win.start_search()
            busy = [win.job]
            yield lambda: win.job is None or time.monotonic() - t0 > 90
            t1 = time.monotonic()
            gaps = np.diff([t0] + [t for t in win.tick_times if t0 <= t <= t1] + [t1])
            obs["search"] = {"busy": busy, "seconds": t1 - t0, "ticks": win.ticks - k0,
                             "max_gap": float(gaps.max()), "seeds": [r["seed"] for r in viewer.runs],
                             "faces": viewer.faces.tolist(), "texts": win.texts(), "items": win._run_items}

            win.save_json(out + ".shown.json")
            win.save_png(out + ".view.png")
            yield lambda: "wrote " + out + ".view.png" in viewer.message
            obs["saved"] = win.texts()["message"]
        except Exception:
            obs["error"] = traceback.format_exc()
        with open(out, "w") as fh:
            json.dump(obs, fh)
        win.quit()

    win.drive(script())
    win.app.run()
    """
)


@pytest.fixture(scope="module")
def window_run(result_json, tmp_path_factory) -> dict:
    """Observations of one scripted session with the real window (see DRIVER)."""
    if XVFB is None:
        pytest.skip("xvfb-run is not installed (apt-get install xvfb)")
    d = tmp_path_factory.mktemp("window")
    script, out = d / "driver.py", d / "obs.json"
    script.write_text(DRIVER)
    res = under_xvfb(sys.executable, str(script), str(result_json), str(out))
    assert out.exists(), f"the window driver wrote nothing (exit {res.returncode}): {res.stderr[-2000:]}"
    obs = json.loads(out.read_text())
    assert "error" not in obs, obs["error"]
    obs["_out"] = str(out)
    return obs


def hue_matches(pixel: np.ndarray, color: tuple[float, float, float]) -> bool:
    """A lit pixel of a contact's glyph: its strongest channel is the colour's, clearly saturated."""
    p = pixel.astype(float)
    return int(np.argmax(p)) == int(np.argmax(color)) and p.max() - p.min() > 40


@pytest.mark.slow
def test_window_shows_the_contacts_where_they_project(window_run, session):
    o = window_run["start"]
    img = np.load(window_run["_out"] + ".start.npy")
    w, h = o["size"]
    assert img.shape == (h, w, 3)
    view, proj = np.array(o["view"]), np.array(o["proj"])
    level = session.hierarchy.levels[0]
    faces = np.array(o["faces"])
    pts, inward = level.midpoints[faces], level.normals[faces]
    eye = np.linalg.inv(view)[:3, 3]
    checked = 0
    for i in range(len(faces)):
        # points on the contact's glyph: inside its marker, and on its normal arrow
        probes = pts[i] - np.outer([0.03, 0.25], inward[i])
        probes = probes[~report.occluded(probes, eye, level.vertices, level.faces)]
        for x, y, _ in sc.project(probes, view, proj, w, h):
            xi, yi = int(round(x)), int(round(y))
            patch = img[max(0, yi - 3) : yi + 4, max(0, xi - 3) : xi + 4].reshape(-1, 3)
            assert any(hue_matches(p, report.contact_color(i)) for p in patch), (i, x, y, patch[:5])
            checked += 1
    assert checked >= len(faces)  # the initial view sees something of every contact
    cx, cy, _ = sc.project(session.hierarchy.center[None], view, proj, w, h)[0]
    grey = img[int(cy), int(cx)].astype(int)
    assert grey.max() - grey.min() < 20 and 60 < grey.mean() < 250  # the object, grey and lit
    assert (img[2, 2] > 240).all()  # white background in the corner
    assert o["texts"]["q"] == f"Q {session.doc['grasp']['quality']:.4f}"
    assert o["shown"]["object"] == level.n_faces


@pytest.mark.slow
def test_window_switches_level_and_run(window_run, session):
    runs = session.doc["runs"]
    lv1 = window_run["level1"]
    rec = next(r for r in runs[0]["levels"] if r["level"] == 1)
    assert lv1["level"] == 1 and lv1["slider"] == 1 and lv1["faces"] == rec["end_faces"]
    assert lv1["shown"]["object"] == session.hierarchy.levels[1].n_faces
    assert lv1["texts"]["level"].startswith("level 1 of 2:")
    r1 = window_run["run1"]
    rec = next(r for r in runs[1]["levels"] if r["level"] == 1)
    assert r1["run"] == 1 and r1["selected"] == 1 and r1["faces"] == rec["end_faces"]
    st = window_run["step"]
    if len(rec["path"]) > 1:
        assert st["level"] == 1 and st["faces"] == rec["path"][-2]
    else:  # the previous step is the last grasp of the coarser level
        top = next(r for r in runs[1]["levels"] if r["level"] == 2)
        assert st["level"] == 2 and st["faces"] == top["path"][-1]


@pytest.mark.slow
def test_window_plays_the_search_path(window_run):
    p = window_run["play"]
    assert p["played"][0] == 0 and p["end"] == p["steps"] - 1
    assert p["played"] == sorted(p["played"]) and set(p["played"]) == set(range(p["steps"]))  # every step, in order
    assert p["button"] == "play"  # paused by itself at the end
    assert p["texts"]["step"].startswith(f"step {p['steps']}/{p['steps']}: level 0")


@pytest.mark.slow
def test_window_pick_moves_the_contact_and_rescores(window_run, session):
    import open3d as o3d

    o = window_run["pick"]
    view, proj = np.array(o["view"]), np.array(o["proj"])
    w, h = o["size"]
    origin, direction = sc.pixel_ray(*o["pixel"], view, proj, w, h)
    level = session.hierarchy.levels[0]
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(level.vertices.astype(np.float32), level.faces.astype(np.uint32))
    hit = scene.cast_rays(o3d.core.Tensor(np.concatenate([origin, direction]).astype(np.float32)[None]))
    assert o["face"] == int(hit["primitive_ids"].numpy()[0])  # the face under that pixel
    faces = np.array(o["faces"])
    assert o["face"] == o["target"]  # the face whose midpoint was clicked
    assert faces[o["contact"]] == o["face"]  # the selected contact moved there
    q = l1_quality(level.midpoints[faces][None], level.normals[faces][None], session.hierarchy.center)[0]
    assert o["quality"] == q
    assert o["texts"]["q"] == f"Q {q:.4f}"
    assert o["texts"]["r"] == f"R {centroid_reach(level.midpoints[faces][None])[0]:.3f} (bound 0.5)"
    c = window_run["climb"]
    assert c["start"] == o["faces"] and c["texts"]["message"].startswith("climb: ")


@pytest.mark.slow
def test_window_search_runs_in_the_background(window_run):
    s = window_run["search"]
    assert s["busy"] == ["search"]  # it was still running when start_search returned
    assert sorted(s["seeds"]) == [7, 8] and len(s["items"]) == 2
    assert s["texts"]["progress"].startswith("search done in")
    assert s["ticks"] >= 10  # the event loop kept ticking while it ran
    assert s["max_gap"] < 2.0, s
    assert s["texts"]["message"].startswith("search: 2 run(s), best Q")


@pytest.mark.slow
def test_window_saves_json_and_png(window_run):
    out = window_run["_out"]
    doc = report.load_result(out + ".shown.json")
    assert doc["grasp"]["faces"] is not None and len(doc["runs"]) == 1
    from PIL import Image

    img = Image.open(out + ".view.png")
    w, h = window_run["start"]["size"]
    assert img.size == (w, h)
    assert window_run["saved"] == f"wrote {out}.view.png"


@pytest.mark.slow
@needs_xvfb
def test_screenshot_option_writes_the_window(result_json, tmp_path):
    from PIL import Image

    shot = tmp_path / "shot.png"
    res = under_xvfb(
        sys.executable,
        "-m",
        "graspkit",
        "view",
        str(result_json),
        "--screenshot",
        str(shot),
        "--width",
        "900",
        "--height",
        "640",
    )
    assert res.returncode == 0, res.stderr[-2000:]
    img = np.asarray(Image.open(shot).convert("RGB"))
    assert img.shape == (640, 900, 3)
    assert img[:, -100:].mean() < 90  # the dark panel on the right
    assert (img[:, :400] < 200).any(axis=2).mean() > 0.05  # the object in the 3D view


@pytest.mark.slow
@needs_xvfb
def test_view_of_a_mesh_searches_at_once(tmp_path):
    from PIL import Image

    shot = tmp_path / "mesh.png"
    res = under_xvfb(
        sys.executable,
        "-m",
        "graspkit",
        "view",
        str(BEAN),
        "--levels",
        "1",
        "--no-collision",
        "--screenshot",
        str(shot),
        "--width",
        "800",
        "--height",
        "600",
    )
    assert res.returncode == 0, res.stderr[-2000:]
    img = np.asarray(Image.open(shot).convert("RGB"))[:, :400]
    for i in range(3):  # the searched grasp's glyphs are there
        assert sum(hue_matches(p, report.contact_color(i)) for p in img.reshape(-1, 3)[::7]) > 20


@needs_xvfb
def test_bad_files_are_one_line_errors(tmp_path):
    bad = tmp_path / "bad.off"
    bad.write_text("OFF\n3 1 0\n0 0 0\n")
    for target, problem in ((tmp_path / "missing.json", "no such file"), (bad, "")):
        res = under_xvfb(sys.executable, "-m", "graspkit", "view", str(target), timeout=60)
        assert res.returncode == 2, res.stderr
        lines = [ln for ln in res.stderr.splitlines() if ln.startswith("graspkit")]
        assert len(lines) == 1 and lines[0].startswith(f"graspkit: error: {target}: ") and problem in lines[0]
        assert "Traceback" not in res.stderr
