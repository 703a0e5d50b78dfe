"""`Client`: `graspkit serve` from Python, answering the same `Result` objects as `graspkit.synthesize`.

    client = graspkit.Client("http://127.0.0.1:8765")
    result = client.synthesize("parts/cup.ply", contacts=3, seed=1)      # a path under --mesh-root
    result = client.synthesize("scan.stl", upload=True)                  # the file's bytes
    result = client.synthesize((vertices, faces), reach=0.4)             # arrays
    job = client.submit("parts/cup.ply", restarts=50); client.wait(job)

A failed request is a `GraspkitError` carrying the service's one-line reason (the line
`graspkit run` would print for the same mesh and settings).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from graspkit import extras
from graspkit.errors import GraspkitError
from graspkit.result import Result

#: job states after which a job changes no more
FINAL = ("done", "failed", "cancelled")


class Client:
    """A connection to a `graspkit serve` at `url`; `token`: the bearer token it was started with.

    `timeout` is the HTTP timeout in seconds for one call (None: wait as long as the search takes).
    """

    def __init__(self, url: str, token: str | None = None, timeout: float | None = None) -> None:
        httpx = extras.require("httpx", "serve", "graspkit.Client")
        self.url = url.rstrip("/")
        headers = {} if token is None else {"Authorization": f"Bearer {token}"}
        self._http = httpx.Client(base_url=self.url, headers=headers, timeout=timeout)
        self._httpx = httpx

    def close(self) -> None:
        """Close the connection pool."""
        self._http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ requests

    def _call(self, method: str, path: str, **kwargs: Any) -> Any:
        """The decoded JSON answer; GraspkitError with the service's reason for any error status."""
        try:
            response = self._http.request(method, path, **kwargs)
        except self._httpx.HTTPError as exc:
            raise GraspkitError(self.url, f"cannot reach the grasp service: {type(exc).__name__}: {exc}") from None
        try:
            data = response.json()
        except ValueError:
            data = None
        if response.status_code >= 400:
            if isinstance(data, dict) and "source" in data and "problem" in data:
                raise GraspkitError(str(data["source"]), str(data["problem"]))
            raise GraspkitError(self.url + path, f"HTTP {response.status_code}: {response.text[:200]}")
        if data is None:
            raise GraspkitError(self.url + path, "the service answered something that is not JSON")
        return data

    def _request(self, mesh: Any, upload: bool, settings: dict[str, Any]) -> dict[str, Any]:
        """httpx keyword arguments of a grasp request for `mesh` (path, upload or arrays)."""
        if isinstance(mesh, str | os.PathLike):
            if not upload:
                return {"json": {"mesh": {"path": os.fspath(mesh)}, "settings": settings}}
            path = Path(mesh)
            try:
                data = path.read_bytes()
            except OSError as exc:
                raise GraspkitError(str(path), f"cannot read the mesh to upload: {exc.strerror}") from None
            return {"files": {"file": (path.name, data)}, "data": {"settings": json.dumps(settings)}}
        if upload:
            raise GraspkitError("upload", "only a mesh file can be uploaded; arrays are sent as JSON")
        if hasattr(mesh, "vertices") and hasattr(mesh, "faces"):  # a trimesh.Trimesh, a graspkit Mesh
            from graspkit.mesh import Mesh

            if isinstance(mesh, Mesh):  # normalised: sent back in its input frame, as its file had it
                mesh = (mesh.vertices * mesh.scale + mesh.centroid, mesh.faces)
            else:
                mesh = (mesh.vertices, mesh.faces)
        if isinstance(mesh, tuple | list) and len(mesh) == 2:
            vertices, faces = (np.asarray(a) for a in mesh)
            body = {"vertices": vertices.tolist(), "faces": faces.tolist()}
            return {"json": {"mesh": body, "settings": settings}}
        raise GraspkitError("mesh", f"give a path or (vertices, faces) arrays, got {type(mesh).__name__}")

    # ------------------------------------------------------------------ the API

    def synthesize(self, mesh: Any, *, upload: bool = False, **settings: Any) -> Result:
        """The `Result` of a search on `mesh` (a path on the server under its --mesh-root, a local
        file with ``upload=True``, ``(vertices, faces)`` or an object with ``vertices`` and
        ``faces``: a ``trimesh.Trimesh``, a `graspkit.Mesh`) with `settings` (Settings fields)."""
        return Result(self._call("POST", "/v1/grasps", **self._request(mesh, upload, settings)))

    def certify(self, mesh: Any, *, gap: float = 0.01, time_budget: float | None = None, **settings: Any) -> Result:
        """The `Result` of `graspkit.certify` on `mesh` (a path under the server's --mesh-root, or
        arrays): ``result.doc["certificate"]`` holds the proven upper bound, the best grasp and the gap."""
        request = self._request(mesh, False, settings)
        request["json"]["certify"] = {"gap": gap, "time_budget": time_budget}
        return Result(self._call("POST", "/v1/certify", **request))

    def submit(self, mesh: Any, *, upload: bool = False, **settings: Any) -> str:
        """Start the search as a job; its id at once (follow it with `job`, `wait`, `cancel`)."""
        return str(self._call("POST", "/v1/jobs", **self._request(mesh, upload, settings))["id"])

    def job(self, job_id: str) -> dict[str, Any]:
        """A job's state: ``status`` (queued, running, done, failed, cancelled), ``progress``
        (runs done, runs total, best Q so far), ``error`` when it failed, ``result`` when done."""
        return dict(self._call("GET", f"/v1/jobs/{job_id}"))

    def cancel(self, job_id: str) -> dict[str, Any]:
        """Cancel a job (its worker process is freed); its state afterwards."""
        return dict(self._call("DELETE", f"/v1/jobs/{job_id}"))

    def wait(self, job_id: str, timeout: float | None = None, poll: float = 0.2) -> Result:
        """The `Result` of a job once it is done; GraspkitError if it failed, was cancelled or
        `timeout` seconds passed first."""
        end = None if timeout is None else time.monotonic() + timeout
        while True:
            state = self.job(job_id)
            if state["status"] == "done":
                return Result(state["result"])
            if state["status"] in FINAL:
                raise GraspkitError(
                    str(state.get("source", f"job {job_id}")), str(state.get("problem", state["status"]))
                )
            if end is not None and time.monotonic() > end:
                raise GraspkitError(f"job {job_id}", f"not done after {timeout:g} s (still {state['status']})")
            time.sleep(poll)

    def plugins(self) -> dict[str, list[dict[str, Any]]]:
        """The service's registered strategies by group."""
        return dict(self._call("GET", "/v1/plugins"))

    def settings(self) -> list[dict[str, Any]]:
        """Every setting a request may give: name, kind, default, range, help."""
        return list(self._call("GET", "/v1/settings"))

    def health(self) -> dict[str, Any]:
        """The service's status, worker processes and job counts."""
        return dict(self._call("GET", "/v1/health"))
