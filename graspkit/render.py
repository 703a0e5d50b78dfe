"""Off-screen rendering of simple lit triangle scenes, headless, through pluggable renderers.

A `Scene` is a list of coloured triangle meshes (`Geometry`) seen by a pinhole `Camera`. Renderers
register in the entry-point group `graspkit.renderer`; graspkit ships two:

- `open3d`: Open3D's Filament `OffscreenRenderer` (Mesa's software Vulkan driver works headless);
- `osmesa`: VTK with its OSMesa render window (`pip install 'graspkit[osmesa]'`, `libosmesa6`).

Renderer start-up can abort the whole process on a machine without the right drivers, and
Filament may abort at interpreter exit, so `render_batch` always renders in a child process
(`python -m graspkit.render`): a failure becomes a one-line reason, never a crash of graspkit.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from graspkit import extras

GROUP = "graspkit.renderer"
#: most renderer child processes at a time (each holds a renderer: Open3D's takes about 300 MB)
MAX_RENDER_WORKERS = 4
#: fallback when graspkit's own entry points are not installed (e.g. a stale editable install)
BUILTIN = {"open3d": "graspkit.render:Open3DRenderer", "osmesa": "graspkit.render:OSMesaRenderer"}
BACKGROUND = (1.0, 1.0, 1.0)


@dataclass
class Geometry:
    """A triangle mesh with per-vertex colours (0..1) and normals; `lit=False` shows flat colour."""

    vertices: np.ndarray  # (N, 3)
    triangles: np.ndarray  # (T, 3)
    colors: np.ndarray  # (N, 3)
    normals: np.ndarray  # (N, 3)
    lit: bool = True


@dataclass
class Camera:
    """A pinhole camera: eye looking at target, vertical field of view in degrees, image size."""

    eye: np.ndarray
    target: np.ndarray
    up: np.ndarray
    fov: float
    width: int
    height: int
    near: float = 0.05
    far: float = 100.0

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Right, true up and forward unit vectors of the view."""
        forward = np.asarray(self.target, float) - np.asarray(self.eye, float)
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, self.up)
        right /= np.linalg.norm(right)
        return right, np.cross(right, forward), forward

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates (x right, y down, origin top-left) and depth of (N, 3) points -> (N, 3)."""
        right, up, forward = self.basis()
        rel = np.atleast_2d(points) - np.asarray(self.eye, float)
        x, y, z = rel @ right, rel @ up, rel @ forward
        f = 0.5 * self.height / np.tan(np.radians(self.fov) / 2.0)
        return np.stack([0.5 * self.width + f * x / z, 0.5 * self.height - f * y / z, z], axis=1)

    def light_direction(self) -> np.ndarray:
        """Direction the key light travels: from over the viewer's upper left shoulder."""
        right, up, forward = self.basis()
        d = forward - 0.35 * right - 0.45 * up
        return d / np.linalg.norm(d)


@dataclass
class Scene:
    geometries: list[Geometry] = field(default_factory=list)

    def add(self, g: Geometry) -> None:
        self.geometries.append(g)


class Renderer(Protocol):
    """What a renderer plugin provides: a name, an install hint and in-process rendering."""

    name: str
    install_hint: str

    def render(self, scene: Scene, camera: Camera) -> np.ndarray:
        """The (height, width, 3) uint8 image of `scene` seen by `camera`."""
        ...


# --- geometry builders -------------------------------------------------------------------------


def flat_mesh(vertices: np.ndarray, faces: np.ndarray, face_colors: np.ndarray) -> Geometry:
    """A faceted mesh: every face gets its own vertices, so colours and normals are per face."""
    tri = np.asarray(vertices, float)[np.asarray(faces)]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    colors = np.broadcast_to(np.asarray(face_colors, float).reshape(-1, 3), (len(faces), 3))
    return Geometry(
        tri.reshape(-1, 3),
        np.arange(3 * len(faces)).reshape(-1, 3),
        np.repeat(colors, 3, axis=0),
        np.repeat(n, 3, axis=0),
    )


def _unit_sphere() -> tuple[np.ndarray, np.ndarray]:
    from graspkit.shapes import icosphere

    return icosphere(2)


_SPHERE = _unit_sphere()


def sphere(center: np.ndarray, radius: float, color: tuple[float, float, float]) -> Geometry:
    v, f = _SPHERE
    return Geometry(v * radius + np.asarray(center, float), f.copy(), np.tile(color, (len(v), 1)), v.copy())


def _frame(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors perpendicular to `axis` and to each other."""
    a = np.asarray(axis, float)
    length = np.linalg.norm(a)
    a = a / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
    helper = np.eye(3)[int(np.argmin(np.abs(a)))]
    u = np.cross(a, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(a, u)


def cone(
    apex: np.ndarray, base: np.ndarray, radius: float, color: tuple[float, float, float], sides: int = 16
) -> Geometry:
    """A closed cone from a disc of `radius` around `base` to `apex` (arrow heads)."""
    apex, base = np.asarray(apex, float), np.asarray(base, float)
    axis = apex - base
    u, w = _frame(axis)
    t = 2 * np.pi * np.arange(sides) / sides
    ring = base + radius * (np.cos(t)[:, None] * u + np.sin(t)[:, None] * w)
    verts = np.vstack([ring, apex, base])
    i = np.arange(sides)
    j = (i + 1) % sides
    tris = np.vstack([np.stack([i, j, np.full(sides, sides)], 1), np.stack([j, i, np.full(sides, sides + 1)], 1)])
    normals = np.vstack([ring - base, axis, -axis])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return Geometry(verts, tris, np.tile(color, (len(verts), 1)), normals)


def tube(points: np.ndarray, radius: float, color: tuple[float, float, float], sides: int = 8) -> Geometry:
    """A tube along a polyline (paths, cone edges, arrow shafts); consecutive duplicates are dropped."""
    p = np.asarray(points, float)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-9])
    p = p[keep]
    if len(p) < 2:
        return sphere(p[0], radius, color)
    t = 2 * np.pi * np.arange(sides) / sides
    rings, normals = [], []
    for k in range(len(p)):
        d = p[min(k + 1, len(p) - 1)] - p[max(k - 1, 0)]
        u, w = _frame(d)
        n = np.cos(t)[:, None] * u + np.sin(t)[:, None] * w
        rings.append(p[k] + radius * n)
        normals.append(n)
    verts, norms = np.vstack(rings), np.vstack(normals)
    tris = []
    i = np.arange(sides)
    j = (i + 1) % sides
    for k in range(len(p) - 1):
        a, b = k * sides, (k + 1) * sides
        tris += [np.stack([a + i, a + j, b + j], 1), np.stack([a + i, b + j, b + i], 1)]
    return Geometry(verts, np.vstack(tris), np.tile(color, (len(verts), 1)), norms)


def merge(geometries: list[Geometry]) -> list[Geometry]:
    """Concatenate geometries with the same `lit` flag: fewer draw calls, same picture."""
    out = []
    for lit in (True, False):
        group = [g for g in geometries if g.lit == lit]
        if not group:
            continue
        offsets = np.cumsum([0] + [len(g.vertices) for g in group[:-1]])
        out.append(
            Geometry(
                np.vstack([g.vertices for g in group]),
                np.vstack([g.triangles + o for g, o in zip(group, offsets, strict=True)]),
                np.vstack([g.colors for g in group]),
                np.vstack([g.normals for g in group]),
                lit,
            )
        )
    return out


# --- renderers ---------------------------------------------------------------------------------


class Open3DRenderer:
    """Open3D's Filament OffscreenRenderer; the slow screen-space effects are off for software GL."""

    name = "open3d"
    #: Filament (0.20, software Vulkan) can stall forever on a frame after the scene changed, so
    #: every frame gets its own process
    frames_per_process = 1
    install_hint = "Open3D needs Mesa's drivers: apt-get install libvulkan1 mesa-vulkan-drivers libegl1 libgl1"

    def __init__(self) -> None:
        self._renderers: dict[tuple[int, int], Any] = {}
        self._frame = 0

    def _renderer(self, width: int, height: int) -> Any:
        from open3d.visualization import rendering

        key = (width, height)
        if key not in self._renderers:
            r = rendering.OffscreenRenderer(width, height)
            r.scene.set_background([*BACKGROUND, 1.0])
            r.scene.show_skybox(False)
            # each of these costs seconds per frame on a software rasteriser and adds nothing here
            r.scene.view.set_post_processing(False)
            r.scene.view.set_antialiasing(False)
            r.scene.view.set_ambient_occlusion(False)
            r.scene.view.set_shadowing(False, r.scene.view.ShadowType.PCF)
            self._renderers[key] = r
        return self._renderers[key]

    def render(self, scene: Scene, camera: Camera) -> np.ndarray:
        import open3d as o3d
        from open3d.visualization import rendering

        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
        r = self._renderer(camera.width, camera.height)
        self._frame += 1
        r.scene.clear_geometry()
        for k, g in enumerate(merge(scene.geometries)):
            mesh = o3d.geometry.TriangleMesh(
                o3d.utility.Vector3dVector(g.vertices), o3d.utility.Vector3iVector(g.triangles.astype(np.int32))
            )
            mesh.vertex_colors = o3d.utility.Vector3dVector(np.clip(g.colors, 0, 1))
            mesh.vertex_normals = o3d.utility.Vector3dVector(g.normals)
            mat = rendering.MaterialRecord()
            mat.shader = "defaultLit" if g.lit else "defaultUnlit"
            mat.base_color = [1.0, 1.0, 1.0, 1.0]
            mat.base_roughness = 0.8
            mat.base_reflectance = 0.2
            r.scene.add_geometry(f"f{self._frame}g{k}", mesh, mat)  # fresh names: reusing one can stall Filament
        r.scene.scene.set_sun_light(camera.light_direction().tolist(), [1.0, 1.0, 1.0], 60000)
        r.scene.scene.enable_sun_light(True)
        r.scene.scene.set_indirect_light_intensity(20000)
        r.scene.camera.set_projection(
            camera.fov, camera.width / camera.height, camera.near, camera.far, rendering.Camera.FovType.Vertical
        )
        r.scene.camera.look_at(
            np.asarray(camera.target, float), np.asarray(camera.eye, float), np.asarray(camera.up, float)
        )
        img = np.asarray(r.render_to_image())[..., :3].copy()
        r.scene.clear_geometry()
        return img


class OSMesaRenderer:
    """VTK rendering into Mesa's OSMesa off-screen window: no display, GPU or EGL needed."""

    name = "osmesa"
    install_hint = "pip install 'graspkit[osmesa]' (VTK >= 9.4) and apt-get install libosmesa6"

    def __init__(self) -> None:
        # VTK's PyPI wheels pick the OpenGL window class at run time; ask for OSMesa
        os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkOSOpenGLRenderWindow"
        self._windows: dict[tuple[int, int], Any] = {}

    def _window(self, width: int, height: int) -> Any:
        extras.require("vtkmodules", "osmesa", "--renderer osmesa")
        from vtkmodules import vtkRenderingOpenGL2  # noqa: F401  (registers the OpenGL classes)
        from vtkmodules.vtkRenderingCore import vtkRenderWindow

        key = (width, height)
        if key not in self._windows:
            win = vtkRenderWindow()
            if win.GetClassName() != "vtkOSOpenGLRenderWindow":
                raise RuntimeError(f"VTK made a {win.GetClassName()}, not an OSMesa window (VTK < 9.4?)")
            win.SetOffScreenRendering(1)
            win.SetSize(width, height)
            win.SetMultiSamples(0)
            self._windows[key] = win
        return self._windows[key]

    def render(self, scene: Scene, camera: Camera) -> np.ndarray:
        extras.require("vtkmodules", "osmesa", "--renderer osmesa")
        from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray, vtk_to_numpy
        from vtkmodules.vtkCommonCore import vtkPoints
        from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkPolyData
        from vtkmodules.vtkRenderingCore import (
            vtkActor,
            vtkLight,
            vtkPolyDataMapper,
            vtkRenderer,
            vtkWindowToImageFilter,
        )

        win = self._window(camera.width, camera.height)
        ren = vtkRenderer()
        ren.SetBackground(*BACKGROUND)
        for g in merge(scene.geometries):
            pts = vtkPoints()
            pts.SetData(numpy_to_vtk(np.ascontiguousarray(g.vertices, dtype=np.float64), deep=True))
            cells = vtkCellArray()
            conn = np.ascontiguousarray(g.triangles.reshape(-1), dtype=np.int64)
            offsets = np.arange(0, len(conn) + 1, 3, dtype=np.int64)
            cells.SetData(numpy_to_vtkIdTypeArray(offsets, deep=True), numpy_to_vtkIdTypeArray(conn, deep=True))
            poly = vtkPolyData()
            poly.SetPoints(pts)
            poly.SetPolys(cells)
            rgb = numpy_to_vtk(np.ascontiguousarray(np.clip(g.colors, 0, 1) * 255).round().astype(np.uint8), deep=True)
            rgb.SetName("rgb")
            poly.GetPointData().SetScalars(rgb)
            normals = numpy_to_vtk(np.ascontiguousarray(g.normals, dtype=np.float64), deep=True)
            poly.GetPointData().SetNormals(normals)
            mapper = vtkPolyDataMapper()
            mapper.SetInputData(poly)
            mapper.SetColorModeToDirectScalars()
            mapper.ScalarVisibilityOn()
            actor = vtkActor()
            actor.SetMapper(mapper)
            prop = actor.GetProperty()
            if g.lit:
                prop.SetAmbient(0.3)
                prop.SetDiffuse(0.75)
                prop.SetSpecular(0.08)
            else:
                prop.LightingOff()
            ren.AddActor(actor)
        light = vtkLight()
        light.SetLightTypeToSceneLight()
        light.SetPositional(False)
        light.SetFocalPoint(*np.asarray(camera.target, float))
        light.SetPosition(*(np.asarray(camera.target, float) - 10 * camera.light_direction()))
        ren.AddLight(light)
        cam = ren.GetActiveCamera()
        cam.SetPosition(*np.asarray(camera.eye, float))
        cam.SetFocalPoint(*np.asarray(camera.target, float))
        cam.SetViewUp(*np.asarray(camera.up, float))
        cam.SetViewAngle(camera.fov)
        cam.SetClippingRange(camera.near, camera.far)
        win.AddRenderer(ren)
        win.Render()
        grab = vtkWindowToImageFilter()
        grab.SetInput(win)
        grab.SetInputBufferTypeToRGB()
        grab.ReadFrontBufferOff()
        grab.Update()
        out = grab.GetOutput()
        w, h, _ = out.GetDimensions()
        img = vtk_to_numpy(out.GetPointData().GetScalars()).reshape(h, w, 3)[::-1].copy()
        win.RemoveRenderer(ren)
        return img


# --- registry and the child process ------------------------------------------------------------


def available() -> dict[str, str]:
    """Registered renderers (entry points of `graspkit.renderer`, in-process ones too), name ->
    'module:attr', in preference order: graspkit's own first."""
    from graspkit.plugin import registry

    try:
        found = registry.entries("renderer")
    except Exception:  # broken metadata must not hide the built-in renderers
        found = {}
    out = {name: found[name].value for name in sorted(found, key=lambda n: (found[n].distribution != registry.OWN, n))}
    return out or dict(BUILTIN)


def _factory(value: str) -> Any:
    import importlib

    module, _, attr = value.partition(":")
    obj: Any = importlib.import_module(module)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


def load(name: str) -> Any:
    """Instantiate the renderer registered as `name` (in this process)."""
    return _factory(available()[name])()


def _attribute(name: str, key: str, default: Any) -> Any:
    """A class attribute of renderer `name`, read without starting it."""
    try:
        return getattr(_factory(available()[name]), key, default)
    except Exception:
        return default


def install_hint(name: str) -> str:
    """What to install for renderer `name`."""
    return str(_attribute(name, "install_hint", ""))


class RenderFailed(Exception):
    """A renderer could not start or render; the message is one line."""


def render_batch(
    name: str, jobs: list[tuple[Scene, Camera]], timeout: float | None = None, workers: int | None = None
) -> list[np.ndarray]:
    """Render every (scene, camera) with renderer `name` in child processes, images in the jobs' order;
    RenderFailed if it cannot. A renderer with `frames_per_process` gets one child per that many
    frames, `workers` of them at a time (default: one per usable core, at most MAX_RENDER_WORKERS):
    most of a child's time is starting the renderer, on one core."""
    if name not in available():
        raise RenderFailed(f"unknown renderer {name!r}")
    per = int(_attribute(name, "frames_per_process", 0) or 0) or max(1, len(jobs))
    chunks = [jobs[start : start + per] for start in range(0, len(jobs), per)]
    if workers is None:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        workers = min(cores, MAX_RENDER_WORKERS)
    workers = max(1, min(workers, len(chunks)))
    if workers == 1:
        return [image for chunk in chunks for image in _render_in_child(name, chunk, timeout)]
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(workers) as pool:
        done = list(pool.map(lambda chunk: _render_in_child(name, chunk, timeout), chunks))
    return [image for images in done for image in images]


def _render_in_child(name: str, jobs: list[tuple[Scene, Camera]], timeout: float | None) -> list[np.ndarray]:
    timeout = timeout if timeout is not None else 90.0 + 30.0 * len(jobs)
    with tempfile.TemporaryDirectory(prefix="graspkit-render-") as tmp:
        job_file, out_file = os.path.join(tmp, "jobs.pkl"), os.path.join(tmp, "images.npz")
        with open(job_file, "wb") as fh:
            pickle.dump(jobs, fh, protocol=pickle.HIGHEST_PROTOCOL)
        env = dict(os.environ)
        env.setdefault("OPENBLAS_NUM_THREADS", "1")
        try:
            proc = subprocess.run(
                [sys.executable, "-m", "graspkit.render", available()[name], job_file, out_file],
                stdin=subprocess.DEVNULL,
                capture_output=True,
                text=True,
                errors="replace",
                timeout=timeout,
                env=env,
            )
        except subprocess.TimeoutExpired:
            raise RenderFailed(f"{name} did not finish within {timeout:.0f} s") from None
        if proc.returncode != 0 or not os.path.exists(out_file):
            raise RenderFailed(f"{name}: {_reason(proc.stderr, proc.returncode)}")
        with np.load(out_file) as data:
            return [data[f"i{k}"] for k in range(len(jobs))]


def _reason(stderr: str, code: int) -> str:
    """The most telling line of a failed child's stderr."""
    lines = [ln.strip() for ln in stderr.splitlines() if ln.strip()]
    for ln in reversed(lines):
        if ln.startswith("graspkit-render: "):
            return ln.removeprefix("graspkit-render: ")
    if code < 0:
        sig = -code
        tail = f"; last message: {lines[-1][:200]}" if lines else ""
        return f"the renderer crashed (signal {sig}){tail}"
    return lines[-1][:300] if lines else f"exit code {code}"


def _child(argv: list[str]) -> int:
    """Entry of the child process: render the pickled jobs with the renderer class at 'module:attr'
    (importable in the child: an in-process registration must live in a module), write images,
    exit without teardown."""
    value, job_file, out_file = argv
    try:
        with open(job_file, "rb") as fh:
            jobs = pickle.load(fh)
        renderer = _factory(value)()
        images = {f"i{k}": renderer.render(scene, camera) for k, (scene, camera) in enumerate(jobs)}
        for k, (_, camera) in enumerate(jobs):
            if images[f"i{k}"].shape != (camera.height, camera.width, 3):
                raise RuntimeError(f"image {k} has shape {images[f'i{k}'].shape}")
        np.savez(out_file, **images)
    except BaseException as exc:  # report every failure as one line to the parent
        msg = " ".join(f"{type(exc).__name__}: {exc}".split())
        sys.stderr.write(f"graspkit-render: {msg[:300]}\n")
        sys.stderr.flush()
        os._exit(3)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)  # Filament may abort while tearing down at exit; the images are written already


if __name__ == "__main__":
    _child(sys.argv[1:])
