"""The `graspkit view` window: Open3D's GUI toolkit showing a `state.Viewer`.

Everything the window shows comes from `state` (panel text, runs, the shown grasp and its
scores) and `scene` (geometry, labels, camera maths, picking); this module only maps them to
widgets and back. Long work (a hill climb, a search) runs in a background thread and posts its
result to the main thread with `gui.Application.post_to_main_thread`, so the window stays
responsive. The path player and scripted sequences (`drive`, used by `--screenshot` and the
tests) advance on the window's tick events.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
import traceback
from collections.abc import Callable, Generator, Iterator
from dataclasses import replace
from typing import Any

import numpy as np
import open3d as o3d
from open3d.visualization import gui, rendering

from graspkit import render as rd
from graspkit.errors import GraspkitError
from graspkit.settings import SPECS
from graspkit.viewer import scene as sc
from graspkit.viewer.state import Viewer, panel_text, run_items, search_fields

#: seconds between steps while the search path plays
PLAY_INTERVAL = 0.6
#: the panel's width in font heights
PANEL_EM = 24

#: what a `drive` script yields: None (wait one tick), an int (wait that many ticks) or a
#: callable (wait until it returns True)
Script = Generator[Any, None, None]


def to_open3d(g: rd.Geometry) -> o3d.t.geometry.TriangleMesh:
    """An Open3D (tensor) mesh of a report geometry, with its per-vertex colours and normals.

    Tensor meshes, not legacy `TriangleMesh`: with the legacy ones, Open3D 0.20 on Mesa's software
    Vulkan (lavapipe 22.3) now and then spends tens of seconds on one frame after the scene changed,
    which froze the window; tensor meshes take another upload path and do not.
    """
    mesh = o3d.t.geometry.TriangleMesh()
    mesh.vertex.positions = o3d.core.Tensor(np.ascontiguousarray(g.vertices, np.float32))
    mesh.vertex.normals = o3d.core.Tensor(np.ascontiguousarray(g.normals, np.float32))
    mesh.vertex.colors = o3d.core.Tensor(np.ascontiguousarray(np.clip(g.colors, 0, 1), np.float32))
    mesh.triangle.indices = o3d.core.Tensor(np.ascontiguousarray(g.triangles, np.int32))
    return mesh


def material(alpha: float, lit: bool = True) -> rendering.MaterialRecord:
    """The report renderer's material (vertex colours, matte), see-through when alpha < 1."""
    mat = rendering.MaterialRecord()
    if alpha < 1.0:
        mat.shader = "defaultLitTransparency"
    else:
        mat.shader = "defaultLit" if lit else "defaultUnlit"
    mat.base_color = [1.0, 1.0, 1.0, float(alpha)]
    mat.base_roughness = 0.8
    mat.base_reflectance = 0.2
    return mat


class ViewerWindow:
    """One window: the 3D view on the left, the panel on the right."""

    def __init__(self, viewer: Viewer, width: int = 1280, height: int = 800, title: str = "graspkit view") -> None:
        self.viewer = viewer
        self.app = gui.Application.instance
        self.window = self.app.create_window(title, width, height)
        self.ticks = 0
        self.tick_times: list[float] = []
        self.playing = False
        self.play_interval = PLAY_INTERVAL
        self.job: str | None = None
        self.job_started = 0.0
        self.xray = False
        self._last_play = 0.0
        self._names: list[str] = []
        self.shown: dict[str, int] = {}  # part of the scene -> triangles, as last shown
        self._labels: list[Any] = []
        self._generation = 0
        self._scripts: list[tuple[Script, Any]] = []
        self._run_items: list[str] = []
        self._dirty = False  # a redraw is due (post_redraw from inside a tick is not enough)
        self.picker = sc.Picker(viewer)
        em = self.window.theme.font_size
        self.panel_width = PANEL_EM * em
        self._build_scene()
        self._build_panel(em)
        self.window.add_child(self.scene)
        self.window.add_child(self.panel)
        self.window.set_on_layout(self._on_layout)
        self.window.set_on_tick_event(self._on_tick)
        self.refresh()
        self.fit_view(max(64, width - self.panel_width), height)

    # ---- construction

    def _build_scene(self) -> None:
        self.scene = gui.SceneWidget()
        self.scene.scene = rendering.Open3DScene(self.window.renderer)
        s = self.scene.scene
        s.set_background([*rd.BACKGROUND, 1.0])
        s.show_skybox(False)
        # the report renderer's settings: screen-space effects cost seconds per frame in software
        s.view.set_post_processing(False)
        s.view.set_antialiasing(False)
        s.view.set_ambient_occlusion(False)
        s.view.set_shadowing(False, s.view.ShadowType.PCF)
        self.scene.set_on_mouse(self._on_mouse)

    def _build_panel(self, em: float) -> None:
        gap = int(0.25 * em)
        indent = gui.Margins(int(0.5 * em), 0, 0, 0)
        self.panel = gui.ScrollableVert(gap, gui.Margins(int(0.5 * em), int(0.5 * em), int(0.5 * em), int(0.5 * em)))
        self.labels: dict[str, gui.Label] = {}

        def label(key: str, parent: Any) -> gui.Label:
            w = gui.Label("")
            self.labels[key] = w
            parent.add_child(w)
            return w

        def row(parent: Any) -> gui.Horiz:
            h = gui.Horiz(int(0.6 * em))
            parent.add_child(h)
            return h

        def section(title: str) -> gui.CollapsableVert:
            v = gui.CollapsableVert(title, gap, indent)
            self.panel.add_child(v)
            return v

        label("title", self.panel)
        label("hierarchy", self.panel)

        grasp = section("Grasp")
        line = row(grasp)
        label("q", line)
        label("r", line)
        label("objective", grasp)
        line = row(grasp)
        for key in ("force_closed", "reachable", "collision_free"):
            label(key, line)
        label("faces", grasp)
        label("message", grasp)

        # a certified result's certificate (graspkit certify); hidden for any other
        self.cert_section = section("Certificate (proven upper bound)")
        for key in ("cert_bound", "cert_gap", "cert_search", "cert_seed", "cert_note"):
            label(key, self.cert_section)
        self.cert_section.visible = self.viewer.certificate is not None

        runs = section("Runs (best first)")
        self.run_list = gui.ListView()
        self.run_list.set_max_visible_items(4)
        self.run_list.set_on_selection_changed(lambda value, dbl: self.select_run(self.run_list.selected_index))
        runs.add_child(self.run_list)

        hier = section("Hierarchy level and search path")
        label("level", hier)
        self.level_slider = gui.Slider(gui.Slider.INT)
        self.level_slider.set_limits(0, max(1, self.viewer.session.top))
        self.level_slider.enabled = self.viewer.session.top > 0
        self.level_slider.set_on_value_changed(lambda v: self.set_level(int(v)))
        hier.add_child(self.level_slider)
        label("step", hier)
        line = row(hier)
        self._button("|<", lambda: self.go_step(0), line)
        self._button("<", lambda: self.step(-1), line)
        self.play_button = self._button("play", self.toggle_play, line)
        self._button(">", lambda: self.step(1), line)
        self._button(">|", lambda: self.go_step(-1), line)

        edit = section("Edit (Ctrl+click a face: move the contact there)")
        line = row(edit)
        line.add_child(gui.Label("contact"))
        self.contact_box = gui.Combobox()
        self.contact_box.set_on_selection_changed(lambda text, i: self.select_contact(i))
        line.add_child(self.contact_box)
        self.climb_button = self._button("climb from here", self.climb, line)
        line = row(edit)
        self._button("fit view", lambda: self.fit_view(), line)
        self.xray_box = gui.Checkbox("x-ray")
        self.xray_box.set_on_checked(self._on_xray)
        line.add_child(self.xray_box)

        search = section("Search")
        grid = gui.VGrid(4, gap)
        s = self.viewer.session.settings
        self.edits: dict[str, gui.NumberEdit] = {}
        for f in search_fields():
            e = gui.NumberEdit(gui.NumberEdit.INT if f.integer else gui.NumberEdit.DOUBLE)
            e.set_limits(f.low, f.high)
            e.set_value(getattr(s, f.name))
            e.set_preferred_width(int(4.5 * em))
            e.set_on_value_changed(lambda v: self.apply_settings())
            grid.add_child(gui.Label(f.name))
            grid.add_child(e)
            self.edits[f.name] = e
        search.add_child(grid)
        self.finger_box = gui.Checkbox(SPECS["fingertip"].label or "fingertip")
        self.finger_box.checked = s.fingertip
        self.finger_box.set_on_checked(lambda checked: self.apply_settings())
        search.add_child(self.finger_box)
        line = row(search)
        self.run_button = self._button("run", self.start_search, line)
        self.progress = gui.ProgressBar()
        line.add_child(self.progress)
        label("progress", search)

        line = row(self.panel)
        self._button("save JSON", self._ask_json, line)
        self._button("save PNG", self._ask_png, line)

    def _button(self, text: str, action: Callable[[], Any], parent: Any) -> gui.Button:
        b = gui.Button(text)
        b.set_on_clicked(action)
        parent.add_child(b)
        return b

    def _on_layout(self, ctx: Any) -> None:
        r = self.window.content_rect
        pw = min(self.panel_width, r.width // 2)
        self.scene.frame = gui.Rect(r.x, r.y, r.width - pw, r.height)
        self.panel.frame = gui.Rect(r.get_right() - pw, r.y, pw, r.height)

    # ---- mapping the state to widgets and geometry

    def refresh(self, geometry: bool = True) -> None:
        """Show the viewer's state: panel text, run list, slider, contact choice and the scene."""
        relayout = False
        for key, value in panel_text(self.viewer).items():
            if key in self.labels and self.labels[key].text != value:
                self.labels[key].text = value
                relayout = True
        certified = self.viewer.certificate is not None
        if self.cert_section.visible != certified:
            self.cert_section.visible = certified
            relayout = True
        items = run_items(self.viewer)
        if items != self._run_items:
            self.run_list.set_items(items)
            self._run_items = items
        if items:
            self.run_list.selected_index = self.viewer.run_index
        self.level_slider.int_value = self.viewer.level
        faces = self.viewer.faces
        m = len(faces) if faces is not None else 0
        if self.contact_box.number_of_items != m:
            self.contact_box.clear_items()
            for i in range(m):
                self.contact_box.add_item(f"c{i + 1}")
        if m:
            self.contact_box.selected_index = self.viewer.selected
        self.play_button.text = "pause" if self.playing else "play"
        busy = self.job is not None
        for b in (self.run_button, self.climb_button):
            b.enabled = not busy
        self.climb_button.enabled = not busy and faces is not None
        for e in self.edits.values():
            e.enabled = not busy
        self.finger_box.enabled = not busy
        if geometry:
            self._show_geometry()
        if relayout:  # a label's size follows its text only after a layout pass (else it wraps over itself)
            self.window.set_needs_layout()
        self._dirty = True
        self.window.post_redraw()

    def _show_geometry(self) -> None:
        s = self.scene.scene
        for name in self._names:
            s.remove_geometry(name)
        for lab in self._labels:
            self.scene.remove_3d_label(lab)
        self._names, self._labels = [], []
        self._generation += 1
        parts = sc.parts(self.viewer, self.xray)
        self.shown = {p.name: sum(len(g.triangles) for g in p.geometry) for p in parts}
        # everything opaque in one mesh: one draw call, which counts on a software rasteriser
        opaque = rd.merge([g for p in parts if p.alpha >= 1.0 for g in p.geometry])
        layers = [(g, 1.0) for g in opaque] + [
            (g, p.alpha) for p in parts if p.alpha < 1.0 for g in rd.merge(p.geometry)
        ]
        for k, (g, alpha) in enumerate(layers):
            name = f"layer-{self._generation}-{k}"  # fresh names each time, as graspkit.render does
            s.add_geometry(name, to_open3d(g), material(alpha, g.lit))
            self._names.append(name)
        for pos, text, color in sc.labels(self.viewer, self.xray):
            lab = self.scene.add_3d_label(np.asarray(pos, np.float32), text)
            lab.color = gui.Color(*[float(c) for c in color])
            self._labels.append(lab)

    def fit_view(self, width: int | None = None, height: int | None = None) -> None:
        """Point the camera at the shown grasp (`scene.initial_camera`) and light it as the report does."""
        w = width or max(64, self.scene.frame.width)
        h = height or max(64, self.scene.frame.height)
        cam = sc.initial_camera(self.viewer, w, h)
        bbox = o3d.geometry.AxisAlignedBoundingBox(np.full(3, -1.2), np.full(3, 1.2))
        self.scene.setup_camera(cam.fov, bbox, np.zeros(3, np.float32))
        self.scene.look_at(
            np.asarray(cam.target, np.float32), np.asarray(cam.eye, np.float32), np.asarray(cam.up, np.float32)
        )
        s = self.scene.scene.scene
        s.set_sun_light(cam.light_direction().tolist(), [1.0, 1.0, 1.0], 60000)
        s.enable_sun_light(True)
        s.set_indirect_light_intensity(20000)
        self.window.post_redraw()

    def camera_matrices(self) -> tuple[np.ndarray, np.ndarray, int, int]:
        """The 3D view's view and projection matrices and its size in pixels."""
        cam = self.scene.scene.camera
        f = self.scene.frame
        return (
            np.asarray(cam.get_view_matrix(), float),
            np.asarray(cam.get_projection_matrix(), float),
            f.width,
            f.height,
        )

    def texts(self) -> dict[str, str]:
        """The panel's label texts as shown (for tests and scripts)."""
        return {k: w.text for k, w in self.labels.items()}

    # ---- user actions

    def select_run(self, index: int) -> None:
        if index < 0 or index == self.viewer.run_index:
            return
        self.viewer.set_run(index)
        self.refresh()

    def set_level(self, level: int) -> None:
        if level != self.viewer.level or self.viewer.edited:
            self.viewer.set_level(level)
        self.refresh()

    def step(self, delta: int) -> bool:
        """One step along the search path (delta +1 or -1); False at an end."""
        moved = self.viewer.next_step() if delta > 0 else self.viewer.prev_step()
        self.refresh()
        return moved

    def go_step(self, index: int) -> None:
        n = len(self.viewer.steps)
        if n:
            self.viewer.set_step(index % n)
        self.refresh()

    def toggle_play(self) -> None:
        """Animate the search path from the shown step (from the start when at its end)."""
        self.playing = not self.playing
        if self.playing and self.viewer.steps and self.viewer.step == len(self.viewer.steps) - 1:
            self.viewer.set_step(0)
        self._last_play = time.monotonic()
        self.refresh(geometry=self.playing)

    def select_contact(self, index: int) -> None:
        self.viewer.select_contact(index)
        self.refresh()

    def pick_pixel(self, x: float, y: float) -> int | None:
        """Move the selected contact to the face under pixel (x, y) of the 3D view; the mouse's path."""
        view, proj, w, h = self.camera_matrices()
        face = self.picker.pick(x, y, view, proj, w, h)
        if face is None:
            self.viewer.message = "no face of the object under the mouse"
        else:
            self.viewer.move_contact(face)
        self.refresh()
        return face

    def _on_mouse(self, event: Any) -> Any:
        if (
            event.type == gui.MouseEvent.Type.BUTTON_DOWN
            and event.is_button_down(gui.MouseButton.LEFT)
            and event.is_modifier_down(gui.KeyModifier.CTRL)
        ):
            self.pick_pixel(event.x - self.scene.frame.x, event.y - self.scene.frame.y)
            return gui.Widget.EventCallbackResult.CONSUMED
        return gui.Widget.EventCallbackResult.IGNORED

    def _on_xray(self, checked: bool) -> None:
        self.xray = bool(checked)
        self.refresh()

    def apply_settings(self) -> None:
        """Read the search widgets into the session's settings; the shown scores follow at once."""
        session = self.viewer.session
        old = session.settings
        numbers = {
            f.name: int(self.edits[f.name].int_value) if f.integer else float(self.edits[f.name].double_value)
            for f in search_fields()
        }
        new = replace(old, **numbers, fingertip=bool(self.finger_box.checked))
        session.settings = new
        try:
            session.feasibility()
        except GraspkitError as exc:
            session.settings = replace(new, fingertip=False)
            self.finger_box.checked = False
            self.viewer.message = f"fingertip check off: {exc}"
        self.refresh()

    def set_settings(self, **values: Any) -> None:
        """Set search widgets by name (contacts, mu, reach, seed, restarts, fingertip) and apply them."""
        for key, value in values.items():
            if key == "fingertip":
                self.finger_box.checked = bool(value)
            else:
                self.edits[key].set_value(value)
        self.apply_settings()

    # ---- background jobs

    def _start_job(self, name: str, work: Callable[[], Any], done: Callable[[Any], None]) -> bool:
        """Run `work` in a thread; `done(result)` runs on the main thread. False if a job is running."""
        if self.job is not None:
            return False
        self.job, self.job_started = name, time.monotonic()
        self.progress.value = 0.0
        self.labels["progress"].text = f"{name}..."
        self.refresh(geometry=False)

        def body() -> None:
            try:
                out = work()
            except GraspkitError as exc:
                msg = str(exc)
                self._post(lambda: self._job_failed(msg))
            except Exception as exc:  # a strategy (often a plugin) failed: report, keep the window
                msg = f"{name} failed: {type(exc).__name__}: {exc}"
                self._post(lambda: self._job_failed(msg))
            else:
                self._post(lambda: self._job_done(done, out))

        threading.Thread(target=body, name=f"graspkit-view-{name}", daemon=True).start()
        return True

    def _post(self, fn: Callable[[], None]) -> None:
        self.app.post_to_main_thread(self.window, fn)

    def _job_done(self, done: Callable[[Any], None], out: Any) -> None:
        took = time.monotonic() - self.job_started
        name = self.job
        self.job = None
        self.progress.value = 1.0
        self.labels["progress"].text = f"{name} done in {took:.1f} s"
        done(out)

    def _job_failed(self, message: str) -> None:
        self.job = None
        self.progress.value = 0.0
        self.labels["progress"].text = "failed"
        self.viewer.message = message
        self.refresh(geometry=False)

    def climb(self) -> bool:
        """'climb from here': Alg. 2 from the shown grasp on the shown level, in the background."""
        faces, level = self.viewer.faces, self.viewer.level
        if faces is None:
            return False
        session = self.viewer.session

        def done(climb: Any) -> None:
            self.viewer.apply_climb(climb, level, faces)
            self.refresh()

        return self._start_job("climb", lambda: session.climb(level, faces.copy()), done)

    def start_search(self) -> bool:
        """'run': `graspkit run` with the panel's settings, in the background; progress in the panel."""
        self.apply_settings()
        session = self.viewer.session
        try:
            session.feasibility()  # build the fingertip masks here, not in two threads
        except GraspkitError as exc:
            self.viewer.message = str(exc)
            self.refresh(geometry=False)
            return False

        def progress(done: int, total: int, run: Any) -> None:
            self._post(lambda: self._on_progress(done, total, run))

        def done(doc: dict[str, Any]) -> None:
            self.playing = False
            self.viewer.load_document(doc)
            g = doc["grasp"]
            self.viewer.message = f"search: {len(doc['runs'])} run(s), best Q {g['quality']:.4f}"
            self.refresh()

        return self._start_job("search", lambda: session.search(progress), done)

    def _on_progress(self, done: int, total: int, run: Any) -> None:
        if self.job != "search":
            return
        self.progress.value = done / max(1, total)
        self.labels["progress"].text = f"run {done}/{total} seed {run.seed}: Q {run.quality:.4f}"

    # ---- saving

    def save_json(self, path: str) -> None:
        """Write the shown grasp as a graspkit.result/1 document."""
        from graspkit.viewer.session import save_json

        try:
            save_json(self.viewer.shown_document(), path, (self.viewer.session.path,))
            self.viewer.message = f"wrote {path}"
        except (GraspkitError, OSError) as exc:
            self.viewer.message = f"save JSON failed: {exc}"
        self.refresh(geometry=False)

    def capture(self, callback: Callable[[np.ndarray], None]) -> None:
        """The 3D view's next frame as an (H, W, 3) uint8 array, passed to `callback`."""
        self.scene.scene.scene.render_to_image(lambda img: callback(np.asarray(img)[..., :3].copy()))
        self.scene.force_redraw()  # the image comes with the next frame drawn; make sure there is one
        self._dirty = True
        self.window.post_redraw()

    def save_png(self, path: str) -> None:
        """Write the 3D view (`render_to_image`) as a PNG."""

        from graspkit.viewer.session import save_png

        def write(img: np.ndarray) -> None:
            try:
                save_png(img, path, (self.viewer.session.path,))
                msg = f"wrote {path}"
            except (GraspkitError, OSError) as exc:
                msg = f"save PNG failed: {exc}"
            self._post(lambda: self._message(msg))

        self.capture(write)

    def _message(self, text: str) -> None:
        self.viewer.message = text
        self.refresh(geometry=False)

    def _ask(self, title: str, suffix: str, description: str, action: Callable[[str], None]) -> None:
        dlg = gui.FileDialog(gui.FileDialog.SAVE, title, self.window.theme)
        dlg.add_filter(suffix, description)

        def done(path: str) -> None:
            self.window.close_dialog()
            action(path if path.endswith(suffix) else path + suffix)

        dlg.set_on_cancel(self.window.close_dialog)
        dlg.set_on_done(done)
        self.window.show_dialog(dlg)

    def _ask_json(self) -> None:
        self._ask("Save the shown grasp", ".json", "graspkit result (.json)", self.save_json)

    def _ask_png(self) -> None:
        self._ask("Save the 3D view", ".png", "PNG image (.png)", self.save_png)

    # ---- ticks: the player and scripts

    def _on_tick(self) -> bool:
        self.ticks += 1
        now = time.monotonic()
        self.tick_times.append(now)
        if len(self.tick_times) > 4096:
            del self.tick_times[:2048]
        redraw = False
        if self.playing and now - self._last_play >= self.play_interval:
            self._last_play = now
            if not self.viewer.next_step():
                self.playing = False
            self.refresh()
            redraw = True
        if self.job is not None and self.job != "search":
            self.labels["progress"].text = f"{self.job}... {now - self.job_started:.1f} s"
        elif self.job == "search" and self.progress.value == 0.0:
            self.labels["progress"].text = f"search... {now - self.job_started:.1f} s"
        self._advance_scripts()
        redraw, self._dirty = redraw or self._dirty, False
        return redraw

    def quit(self) -> None:
        """Leave the event loop. Posted, never called from a tick: quitting inside a tick callback
        makes Open3D (0.20) crash on the events still queued for the closed window."""
        self._post(self.app.quit)

    def drive(self, script: Script) -> None:
        """Run a generator on the main thread, one yield per tick (see `Script`)."""
        self._scripts.append((script, None))

    def _advance_scripts(self) -> None:
        current, self._scripts = self._scripts, []
        keep = []
        for script, wait in current:
            if isinstance(wait, int) and wait > 0:
                keep.append((script, wait - 1))
            elif callable(wait) and not wait():
                keep.append((script, wait))
            else:
                try:
                    keep.append((script, next(script)))
                except StopIteration:
                    pass
                except Exception:  # a broken script must not take the window down with it
                    traceback.print_exc()
        self._scripts = keep + self._scripts  # with any a script started meanwhile

    # ---- screenshots

    def grab_window(self) -> np.ndarray | None:
        """The whole window (3D view and panel) as shown on an X display, or None where it cannot be read."""
        try:
            from PIL import ImageGrab

            f = self.window.os_frame
            img = ImageGrab.grab(bbox=(f.x, f.y, f.x + f.width, f.y + f.height))
            out = np.asarray(img.convert("RGB"))
            return out if out.shape[:2] == (f.height, f.width) else None
        except Exception:  # no XCB support, Wayland, a remote display: fall back to the 3D view
            return None

    def screenshot(self, path: str, done: Callable[[str | None], None]) -> None:
        """Once any search has finished and the view has settled: save the window (or the 3D view) to
        `path` and call `done(None)`, or `done(reason)` if it could not be written."""

        def script() -> Script:
            yield lambda: self.job is None
            yield 5
            box: dict[str, np.ndarray] = {}
            self.capture(lambda img: box.setdefault("view", img))
            yield lambda: "view" in box
            yield 3
            img = self.grab_window()
            if img is None:
                img = box["view"]
            from graspkit.viewer.session import save_png

            try:
                save_png(img, path)
            except (GraspkitError, OSError) as exc:
                done(f"cannot write {path}: {exc}")
                return
            done(None)

        self.drive(script())


def open_window(viewer: Viewer, width: int, height: int, title: str) -> ViewerWindow:
    """Initialise Open3D's GUI application (once per process) and open a viewer window."""
    global _INITIALISED
    if not _INITIALISED:
        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
        with quiet_stdout():  # Filament's engine and Vulkan driver announce themselves on stdout
            gui.Application.instance.initialize()
        _INITIALISED = True
    with quiet_stdout():
        return ViewerWindow(viewer, width, height, title)


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Send what native code writes to this process's standard output to /dev/null meanwhile.

    Filament (the renderer of Open3D's GUI) prints ~8 lines about its engine and driver on
    stdout when the first window opens, which would mix with a command's own output. Only file
    descriptor 1 of this process is redirected, and restored after; Python's own writes are
    flushed first.
    """
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no standard output at all: nothing to keep quiet
        yield
        return
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.close(devnull)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


_INITIALISED = False
