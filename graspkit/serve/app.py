"""The HTTP/JSON service: FastAPI routes over a `Pool` of warm worker processes.

Requests and answers are JSON (the answer to a search is the `graspkit.result/1` document); an
error is ``{"error": "source: problem", "source": ..., "problem": ...}``, the same line the CLI
prints, with 400 (bad mesh), 401 (token), 403 (path outside --mesh-root), 404, 413 (too large),
422 (bad settings or body), 499 (cancelled), 500 (a worker died), 503 (shutting down) or 504
(over --timeout).
"""

import asyncio
import contextlib
import hashlib
import hmac
import json
import os
import stat
import tempfile
import threading
from collections import OrderedDict
from collections.abc import AsyncIterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from graspkit import extras
from graspkit.errors import GraspkitError
from graspkit.serve.pool import CANCELLED, DONE, FAILED, QUEUED, RUNNING, Pool, Task
from graspkit.settings import SPECS, STRATEGY, Settings

if TYPE_CHECKING:
    from fastapi import FastAPI
    from starlette.requests import Request
    from starlette.responses import Response

#: mesh file types an upload may have
MESH_SUFFIXES = (".off", ".ply", ".obj", ".stl")
#: settings a request may not give: the service decides them
SERVICE_SETTINGS = ("workers",)
#: finished jobs kept for `GET /v1/jobs/{id}` (oldest forgotten first)
KEEP_JOBS = 1000


@dataclass
class Config:
    """What `graspkit serve` was started with (sizes in bytes, times in seconds)."""

    workers: int = 1
    mesh_roots: tuple[Path, ...] = ()
    token: str | None = None
    max_upload: int = 64 << 20
    cache_bytes: int = 512 << 20
    timeout: float | None = None
    ready: Any = None  # called with no arguments once the pool is warm


class HTTPProblem(Exception):
    """An error answer: status code and the one-line ``source: problem``."""

    def __init__(self, code: int, source: str, problem: str) -> None:
        super().__init__(f"{source}: {problem}")
        self.code, self.source, self.problem = code, source, problem


def error_response(code: int, source: str, problem: str) -> "Response":
    """The JSON answer of an error: the one line, and its source and problem apart."""
    responses = extras.require("fastapi.responses", "serve", "graspkit serve")
    headers = {"WWW-Authenticate": "Bearer"} if code == 401 else None
    return responses.JSONResponse(
        {"error": f"{source}: {problem}", "source": source, "problem": problem}, code, headers
    )


# --------------------------------------------------------------------------- checks (pure)


def mesh_path(given: Any, roots: tuple[Path, ...]) -> str:
    """The real path of a requested mesh file, which must be a regular file under one of `roots`.

    Relative paths are taken under each root in turn; ``..`` is refused outright, symlinks are
    resolved and must stay inside the root, and devices, FIFOs and folders are refused.
    """
    if not isinstance(given, str) or not given or "\x00" in given:
        raise HTTPProblem(422, "mesh.path", f"must be a non-empty path string, got {given!r}")
    if not roots:
        raise HTTPProblem(403, given, "mesh paths are not served: start the service with --mesh-root DIR")
    if ".." in Path(given).parts:
        raise HTTPProblem(403, given, "'..' is not allowed in a mesh path")
    candidates = [Path(given)] if os.path.isabs(given) else [root / given for root in roots]
    for candidate in candidates:
        real = Path(os.path.realpath(candidate))
        inside = [r for r in roots if real == r or r in real.parents]
        if os.path.isabs(given) and not inside:
            raise HTTPProblem(403, given, "outside every --mesh-root (after resolving symlinks)")
        if not inside:
            if os.path.lexists(candidate):
                raise HTTPProblem(403, given, "resolves outside its --mesh-root (a symlink out)")
            continue
        try:
            info = os.stat(real)
        except FileNotFoundError:
            continue
        except OSError as exc:
            raise HTTPProblem(400, given, f"cannot read: {exc.strerror}") from None
        if not stat.S_ISREG(info.st_mode):
            raise HTTPProblem(400, given, "not a regular file (a folder, device or FIFO)")
        return str(real)
    raise HTTPProblem(404, given, "no such file under the --mesh-root folders")


def mesh_arrays(mesh: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (N, 3) float, faces (M, 3) int) of a request's arrays; 422 naming the field."""
    out = []
    for name, dtype in (("vertices", np.float64), ("faces", np.int64)):
        value = mesh.get(name)
        try:
            arr = np.asarray(value, dtype=dtype)
        except (TypeError, ValueError, OverflowError):
            arr = None
        if arr is None or arr.ndim != 2 or arr.shape[1] != 3 or len(arr) == 0 or isinstance(value, str):
            kind = "numbers" if name == "vertices" else "integers"
            raise HTTPProblem(422, f"mesh.{name}", f"must be a non-empty list of [x, y, z] {kind}")
        if name == "faces" and not np.array_equal(arr, np.asarray(value, dtype=np.float64)):
            raise HTTPProblem(422, "mesh.faces", "must be whole numbers (vertex indices)")
        out.append(arr)
    return out[0], out[1]


def request_settings(given: Any) -> dict[str, Any]:
    """The request's settings, checked like `graspkit run`'s options (422 naming the keyword)."""
    if given is None:
        return {}
    if not isinstance(given, dict):
        raise HTTPProblem(422, "settings", f"must be an object of Settings fields, got {type(given).__name__}")
    for name in SERVICE_SETTINGS:
        if name in given:
            raise HTTPProblem(
                422, name, "set by the service (graspkit serve --workers): each search runs in one worker"
            )
    from graspkit import api

    try:
        api.strategies(Settings.of(given).check())  # strategy names and their options too, before a worker is busy
    except GraspkitError as exc:
        raise HTTPProblem(422, exc.source, exc.problem) from None
    except TypeError as exc:
        raise HTTPProblem(422, "settings", str(exc)) from None
    return given


def settings_listing() -> list[dict[str, Any]]:
    """Every setting a request may give: name, kind, default, range, choices and help (from `SPECS`)."""
    defaults = Settings()
    out = []
    for name, spec in SPECS.items():
        if name in SERVICE_SETTINGS:
            continue
        kind = "strategy" if spec.kind is STRATEGY else {int: "int", float: "float", bool: "bool", str: "str",
                                                          dict: "options"}[spec.kind]  # fmt: skip
        out.append({"name": name, "kind": kind, "default": getattr(defaults, name), "low": spec.low,
                    "high": spec.high, "low_open": spec.low_open, "high_open": spec.high_open,
                    "optional": spec.optional, "choices": list(spec.choices), "flag": spec.flag,
                    "help": spec.help})  # fmt: skip
    return out


def plugins_listing() -> dict[str, list[dict[str, Any]]]:
    """The registered strategies by group: name, package, description, options and any problem."""
    from graspkit.plugin import GROUPS, registry

    out: dict[str, list[dict[str, Any]]] = {}
    for group in GROUPS:
        rows = []
        for name, entry in sorted(registry.entries(group).items()):
            problem = entry.problem
            rows.append({"name": name, "source": entry.source, "problem": problem,
                         "description": entry.description if problem is None else "",
                         "options": [{"name": o.name, "type": o.type.__name__, "default": o.default, "help": o.help}
                                     for o in (entry.options if problem is None else ())]})  # fmt: skip
        out[group] = rows
    return out


# --------------------------------------------------------------------------- the service


@dataclass
class Service:
    """The pool, the jobs and the temporary folder for uploads, shared by the routes."""

    config: Config
    pool: Pool
    executor: ThreadPoolExecutor
    uploads: Path
    jobs: OrderedDict[str, Task] = field(default_factory=OrderedDict)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def remember(self, task: Task) -> None:
        with self.lock:
            self.jobs[task.id] = task
            finished = [k for k, t in self.jobs.items() if t.finished.is_set()]
            for k in finished[: max(0, len(self.jobs) - KEEP_JOBS)]:
                del self.jobs[k]

    def job(self, job_id: str) -> Task:
        with self.lock:
            task = self.jobs.get(job_id)
        if task is None:
            raise HTTPProblem(404, job_id, "no such job (unknown, or forgotten after 1000 newer ones)")
        return task

    def submit(self, task: Task) -> asyncio.Future[None]:
        return asyncio.get_running_loop().run_in_executor(self.executor, self.service_run, task)

    def service_run(self, task: Task) -> None:
        self.pool.run(task)


async def read_body(request: "Request", limit: int) -> bytes:
    """The request body, refused with 413 as soon as it (or its Content-Length) exceeds `limit`."""
    length = request.headers.get("content-length")
    if length is not None:
        if not length.isdigit():
            raise HTTPProblem(400, "Content-Length", f"not a byte count: {length!r}")
        if int(length) > limit:
            raise HTTPProblem(413, "request", f"{int(length)} bytes is over the limit of {limit} (--max-upload-mb)")
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise HTTPProblem(413, "request", f"over the limit of {limit} bytes (--max-upload-mb)")
        chunks.append(chunk)
    return b"".join(chunks)


def certify_options(given: Any) -> dict[str, Any]:
    """The ``certify`` field of a certify request: ``gap`` (0 <= G < 1, default 0.01) and
    ``time_budget`` (seconds > 0, default none); 422 naming the field otherwise."""
    if given is None:
        given = {}
    if not isinstance(given, dict):
        raise HTTPProblem(422, "certify", 'must be an object such as {"gap": 0.01, "time_budget": 30}')
    unknown = sorted(set(given) - {"gap", "time_budget"})
    if unknown:
        raise HTTPProblem(422, f"certify.{unknown[0]}", "unknown field; certify takes 'gap' and 'time_budget'")
    gap = given.get("gap", 0.01)
    if isinstance(gap, bool) or not isinstance(gap, int | float) or not 0.0 <= gap < 1.0:
        raise HTTPProblem(422, "certify.gap", f"must be a number in [0, 1), got {gap!r}")
    budget = given.get("time_budget")
    if budget is not None and (isinstance(budget, bool) or not isinstance(budget, int | float) or not 0 < budget < 1e9):
        raise HTTPProblem(422, "certify.time_budget", f"must be a positive number of seconds, got {budget!r}")
    return {"gap": float(gap), "time_budget": None if budget is None else float(budget)}


async def parse_task(service: Service, request: "Request", kind: str = "grasps") -> Task:
    """The `Task` of a grasp (or certify) request: a JSON body (mesh path or arrays) or, for a
    grasp request, a multipart upload."""
    body = await read_body(request, service.config.max_upload)
    ctype = request.headers.get("content-type", "")
    if ctype.startswith("multipart/form-data"):
        if kind != "grasps":
            raise HTTPProblem(422, "body", "a certify request is JSON: a mesh path or arrays")
        return await upload_task(service, request, body)
    try:  # a large body (arrays) is decoded off the event loop, which keeps answering meanwhile
        data = json.loads(body) if len(body) < 1 << 20 else await asyncio.to_thread(json.loads, body)
    except (ValueError, UnicodeDecodeError) as exc:
        raise HTTPProblem(400, "body", f"not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise HTTPProblem(422, "body", "must be a JSON object with 'mesh' and optional 'settings'")
    fields = {"mesh", "settings", "certify"} if kind == "certify" else {"mesh", "settings"}
    unknown = sorted(set(data) - fields)
    if unknown:
        raise HTTPProblem(422, unknown[0], f"unknown field; a request has {', '.join(repr(f) for f in sorted(fields))}")
    settings = request_settings(data.get("settings"))
    options = certify_options(data.get("certify")) if kind == "certify" else {}
    mesh = data.get("mesh")
    if not isinstance(mesh, dict) or not ({"path"} == set(mesh) or {"vertices", "faces"} <= set(mesh)):
        raise HTTPProblem(
            422, "mesh", 'must be {"path": ...} or {"vertices": [[x, y, z], ...], "faces": [[i, j, k], ...]}'
        )
    if "path" in mesh:
        path = mesh_path(mesh["path"], service.config.mesh_roots)
        loop = asyncio.get_running_loop()
        digest = await loop.run_in_executor(None, file_hash, path)  # not behind searches waiting for a worker
        source: dict[str, Any] = {"path": path, "hash": digest}
    else:
        name = mesh.get("name", "<arrays>")
        if not isinstance(name, str):
            raise HTTPProblem(422, "mesh.name", "must be text")
        vertices, faces = mesh_arrays(mesh) if len(body) < 1 << 20 else await asyncio.to_thread(mesh_arrays, mesh)
        digest = hashlib.sha256(b"arrays" + vertices.tobytes() + faces.tobytes()).hexdigest()
        source = {"vertices": vertices, "faces": faces, "name": name, "hash": digest}
    return Task(source, settings, service.config.timeout, kind=kind, options=options)


async def upload_task(service: Service, request: "Request", body: bytes) -> Task:
    """The `Task` of a multipart upload: the mesh in field ``file``, settings JSON in ``settings``."""
    requests = extras.require("starlette.requests", "serve", "graspkit serve")
    sent = False

    async def receive() -> dict[str, Any]:
        nonlocal sent
        if sent:
            return {"type": "http.disconnect"}
        sent = True
        return {"type": "http.request", "body": body, "more_body": False}

    try:
        form = await requests.Request(request.scope, receive).form(max_files=1, max_fields=4)
    except Exception as exc:
        raise HTTPProblem(400, "body", f"not a readable multipart form: {exc}") from None
    upload = form.get("file")
    if upload is None or isinstance(upload, str):
        raise HTTPProblem(422, "file", "a multipart upload needs the mesh file in the field 'file'")
    text = form.get("settings") or "{}"
    if not isinstance(text, str):
        raise HTTPProblem(422, "settings", "must be a JSON text field")
    try:
        given = json.loads(text)
    except ValueError as exc:
        raise HTTPProblem(400, "settings", f"not valid JSON: {exc}") from None
    settings = request_settings(given)
    name = os.path.basename(upload.filename or "upload")
    suffix = Path(name).suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise HTTPProblem(422, name, f"unknown mesh type {suffix or '(none)'!r}; upload {', '.join(MESH_SUFFIXES)}")
    data = await upload.read()
    fd, tmp = tempfile.mkstemp(suffix=suffix, dir=service.uploads)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    digest = hashlib.sha256(suffix.encode() + data).hexdigest()
    task = Task({"path": tmp, "hash": digest, "name": name}, settings, service.config.timeout)
    task.cleanup = lambda: os.unlink(tmp) if os.path.exists(tmp) else None
    return task


def file_hash(path: str) -> str:
    """The sha256 of a file's bytes and its type, the mesh's key in the workers' caches."""
    h = hashlib.sha256(Path(path).suffix.lower().encode())
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def answer(task: Task) -> "Response":
    """A finished task's answer: its result document, or its error."""
    responses = extras.require("fastapi.responses", "serve", "graspkit serve")
    if task.status == DONE and task.result is not None:
        text = task.result
        name = task.source.get("name")
        if name is not None and "path" in task.source:  # an upload: its file name, not the temporary path
            doc = json.loads(text)
            doc["mesh"]["path"] = name
            text = json.dumps(doc)
        return responses.Response(text, media_type="application/json")
    source, problem = task.error or ("request", "failed")
    name = task.source.get("name")
    if name is not None and "path" in task.source:  # an upload's errors name its file, not the temporary copy
        source, problem = source.replace(task.source["path"], name), problem.replace(task.source["path"], name)
    return error_response(task.status_code, source, problem)


REQUEST_BODY = {
    "required": True,
    "content": {
        "application/json": {"schema": {"type": "object", "required": ["mesh"], "properties": {
            "mesh": {"oneOf": [
                {"type": "object", "required": ["path"], "properties": {"path": {"type": "string"}}},
                {"type": "object", "required": ["vertices", "faces"], "properties": {
                    "vertices": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
                    "faces": {"type": "array", "items": {"type": "array", "items": {"type": "integer"}}},
                    "name": {"type": "string"}}},
            ]},
            "settings": {"type": "object", "description": "Settings fields (see GET /v1/settings)"}}}},
        "multipart/form-data": {"schema": {"type": "object", "required": ["file"], "properties": {
            "file": {"type": "string", "format": "binary"}, "settings": {"type": "string"}}}},
    },
}  # fmt: skip


async def answered(service: Service, task: Task, request: "Request") -> "Response":
    """Run `task` and answer it; a client that disconnects meanwhile cancels it (the worker is freed)."""
    future = service.submit(task)
    while not task.finished.is_set():
        done, _ = await asyncio.wait({future}, timeout=0.25)
        if not done and await request.is_disconnected():  # nobody waits for it: free the worker
            task.cancel_requested = True
            await future
            break
    await future
    return answer(task)


def create_app(config: Config, pool: Pool) -> "FastAPI":
    """The FastAPI application over a started `pool`, which its lifespan closes at shutdown."""
    extras.require("fastapi", "serve", "graspkit serve")
    from fastapi import APIRouter, Depends, FastAPI, Request
    from fastapi.responses import Response
    from starlette.exceptions import HTTPException as StarletteHTTPException

    from graspkit import __version__

    state: dict[str, Service] = {}

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        loop = asyncio.get_running_loop()
        await loop.run_in_executor(None, request_settings, {})  # the strategies' modules, imported before a request
        with tempfile.TemporaryDirectory(prefix="graspkit-serve-") as uploads:
            executor = ThreadPoolExecutor(max_workers=64, thread_name_prefix="graspkit-serve")
            state["service"] = Service(config, pool, executor, Path(uploads))
            if config.ready is not None:
                config.ready()
            try:
                yield
            finally:
                pool.close()
                executor.shutdown(wait=True, cancel_futures=True)

    app = FastAPI(title="graspkit", version=__version__, lifespan=lifespan,
                  description="Fingertip grasps on triangle meshes (Hang et al., ICRA 2014) as a warm service.")  # fmt: skip

    async def authorize(request: Request) -> None:
        """401 unless the request carries the service's bearer token (when it has one)."""
        if config.token is None:
            return
        scheme, _, token = request.headers.get("authorization", "").partition(" ")
        if scheme.lower() != "bearer" or not hmac.compare_digest(token.strip().encode(), config.token.encode()):
            raise HTTPProblem(401, "Authorization", "missing or wrong bearer token")

    v1 = APIRouter(prefix="/v1", dependencies=[Depends(authorize)])

    def service() -> Service:
        return state["service"]

    @app.exception_handler(HTTPProblem)
    async def on_problem(request: Request, exc: HTTPProblem) -> Response:
        return error_response(exc.code, exc.source, exc.problem)

    @app.exception_handler(StarletteHTTPException)
    async def on_http(request: Request, exc: StarletteHTTPException) -> Response:  # unknown route, wrong method
        return error_response(exc.status_code, f"{request.method} {request.url.path}", str(exc.detail))

    @v1.get("/health", summary="Liveness, the worker processes and the jobs")
    async def health() -> dict[str, Any]:
        s = service()
        with s.lock:
            counts = {k: 0 for k in (QUEUED, RUNNING, DONE, FAILED, CANCELLED)}
            for t in s.jobs.values():
                counts[t.status] = counts.get(t.status, 0) + 1
        return {"status": "ok", "version": __version__, "workers": s.pool.pids(), "replaced": s.pool.replaced,
                "jobs": counts}  # fmt: skip

    @v1.get("/plugins", summary="The registered strategies by group")
    async def plugins() -> dict[str, Any]:
        return plugins_listing()

    @v1.get("/settings", summary="Every setting: kind, default, range, help")
    async def settings() -> list[dict[str, Any]]:
        return settings_listing()

    @v1.post("/grasps", summary="Synthesise grasps; answers the graspkit.result/1 document",
              openapi_extra={"requestBody": REQUEST_BODY})  # fmt: skip
    async def grasps(request: Request) -> Response:
        s = service()
        task = await parse_task(s, request)
        return await answered(s, task, request)

    @v1.post("/certify", summary="A proven upper bound on the best grasp (graspkit.certify)",
             openapi_extra={"requestBody": REQUEST_BODY})  # fmt: skip
    async def certify(request: Request) -> Response:
        s = service()
        task = await parse_task(s, request, kind="certify")
        return await answered(s, task, request)

    @v1.post("/jobs", status_code=202, summary="Start a search as a job; answers its id at once",
              openapi_extra={"requestBody": REQUEST_BODY})  # fmt: skip
    async def submit(request: Request) -> dict[str, Any]:
        s = service()
        task = await parse_task(s, request)
        s.remember(task)
        s.submit(task)
        return {"id": task.id, "status": task.status}

    @v1.get("/jobs/{job_id}", summary="A job's status, progress and, when done, its result")
    async def job(job_id: str) -> Response:
        task = service().job(job_id)
        state_doc = json.dumps(task.state())
        if task.status == DONE and task.result is not None:
            state_doc = state_doc[:-1] + ', "result": ' + bytes(answer(task).body).decode() + "}"
        return Response(state_doc, media_type="application/json")

    @v1.delete("/jobs/{job_id}", summary="Cancel a job (its worker is freed)")
    async def cancel(job_id: str) -> dict[str, Any]:
        task = service().job(job_id)
        if not task.finished.is_set():
            task.cancel_requested = True
            await asyncio.get_running_loop().run_in_executor(None, task.finished.wait, 30)
        return task.state()

    app.include_router(v1)
    return app
