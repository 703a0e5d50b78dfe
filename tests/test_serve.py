"""`graspkit serve` for real: a server subprocess on 127.0.0.1, httpx and `graspkit.Client` as clients."""

from __future__ import annotations

import os
import re
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import graspkit
from graspkit import shapes

httpx = pytest.importorskip("httpx")
pytest.importorskip("fastapi")
pytest.importorskip("uvicorn")

REPO = Path(__file__).resolve().parent.parent
BEAN = REPO / "meshes" / "bean.off"
TOKEN = "s3cret-token-for-the-tests-0123"
#: a search that takes minutes: something to cancel, kill or time out
LONG = {"restarts": 5000}


def start(*args: str, timeout: float = 240.0) -> tuple[subprocess.Popen[str], str]:
    """A `graspkit serve` process on a free port, and its URL once it says it is ready."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-m", "graspkit", "serve", "--port", "0", *args], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        ready, _, _ = select.select([proc.stdout], [], [], 1.0)
        if ready:
            line = proc.stdout.readline()
            match = re.search(r"listening on (http://\S+)", line)
            if match:
                return proc, match.group(1)
        if proc.poll() is not None:
            raise AssertionError(f"graspkit serve exited {proc.returncode}: {proc.stderr.read()}")
    proc.kill()
    raise AssertionError("graspkit serve did not get ready in time")


def stop(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A --mesh-root with the bean, a symlink out of it, a FIFO and a folder."""
    base = tmp_path_factory.mktemp("serve")
    root = base / "meshes"
    root.mkdir()
    (root / "bean.off").write_bytes(BEAN.read_bytes())
    (base / "secret.off").write_bytes(BEAN.read_bytes())
    (root / "out.off").symlink_to(base / "secret.off")
    (root / "inside.off").symlink_to(root / "bean.off")
    os.mkfifo(root / "fifo.off")
    (root / "folder.off").mkdir()
    return root


@pytest.fixture(scope="module")
def server(root: Path, tmp_path_factory: pytest.TempPathFactory):
    """Two workers, a token, a 1 MB upload limit."""
    token_file = tmp_path_factory.mktemp("token") / "token"
    token_file.write_text(TOKEN + "\n")
    proc, url = start("--workers", "2", "--mesh-root", str(root), "--token-file", str(token_file),
                      "--max-upload-mb", "1")  # fmt: skip
    yield url
    stop(proc)


@pytest.fixture(scope="module")
def http(server: str):
    with httpx.Client(base_url=server, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=300) as client:
        yield client


@pytest.fixture(scope="module")
def client(server: str):
    with graspkit.Client(server, token=TOKEN) as c:
        yield c


@pytest.fixture(scope="module")
def local() -> graspkit.Result:
    """The library's own answer for the bean with seed 5."""
    return graspkit.synthesize(str(BEAN), seed=5)


def same_grasp(a: graspkit.Result, b: graspkit.Result) -> None:
    assert list(a.grasp.faces) == list(b.grasp.faces)
    assert a.grasp.quality == pytest.approx(b.grasp.quality, rel=1e-12)
    assert [(r["seed"], r["start_faces"], r["grasp"]["faces"]) for r in a.doc["runs"]] == [
        (r["seed"], r["start_faces"], r["grasp"]["faces"]) for r in b.doc["runs"]
    ]
    assert a.doc["params"] == b.doc["params"]


def wait_busy(http, timeout: float = 60.0) -> list[int]:
    """The pids of the workers that are running a search, once there is one."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        busy = [w["pid"] for w in http.get("/v1/health").json()["workers"] if w["busy"]]
        if busy:
            return busy
        time.sleep(0.05)
    raise AssertionError("no worker became busy")


def wait_workers(http, n: int, timeout: float = 180.0) -> None:
    end = time.monotonic() + timeout
    while len(http.get("/v1/health").json()["workers"]) < n:
        assert time.monotonic() < end, "the pool did not get its workers back"
        time.sleep(0.2)


# --------------------------------------------------------------------------- answers


@pytest.mark.slow
def test_same_grasp_as_the_library(client: graspkit.Client, local: graspkit.Result, root: Path) -> None:
    by_path = client.synthesize("bean.off", seed=5)
    same_grasp(by_path, local)
    assert by_path.doc["schema"] == local.doc["schema"]
    graspkit.result.validate(by_path.doc)
    again = client.synthesize(str(root / "bean.off"), seed=5)  # absolute, inside the root; the worker holds it now
    same_grasp(again, local)
    uploaded = client.synthesize(BEAN, upload=True, seed=5)
    same_grasp(uploaded, local)
    assert uploaded.doc["mesh"]["path"] == "bean.off"
    assert "search_s" in by_path.doc["timings"]


@pytest.mark.slow
def test_arrays_match_the_library(client: graspkit.Client) -> None:
    vertices, faces = shapes.icosphere(2)
    vertices = vertices * np.array([1.0, 0.7, 0.5])
    served = client.synthesize((vertices, faces), seed=2, fingertip=False, restarts=2)
    same_grasp(served, graspkit.synthesize((vertices, faces), seed=2, fingertip=False, restarts=2))
    assert served.doc["mesh"]["path"] == "<arrays>"
    mesh = graspkit.load((vertices * 3.0 + 1.0, faces))  # normalised; the client sends it in its input frame
    again = client.synthesize(mesh, seed=2, fingertip=False, restarts=2)
    local = graspkit.synthesize(mesh, seed=2, fingertip=False, restarts=2)
    assert again.grasp.quality == pytest.approx(local.grasp.quality, rel=1e-12)  # faces index each input's own list
    assert np.allclose(np.sort(again.grasp.points_input, axis=0), np.sort(local.grasp.points_input, axis=0))


@pytest.mark.slow
def test_four_concurrent_requests(client: graspkit.Client, local: graspkit.Result) -> None:
    seeds = [5, 6, 5, 7]
    out: dict[int, graspkit.Result] = {}

    def one(i: int) -> None:
        out[i] = client.synthesize("bean.off", seed=seeds[i])

    threads = [threading.Thread(target=one, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(300)
    assert sorted(out) == [0, 1, 2, 3]
    same_grasp(out[0], local)
    same_grasp(out[2], local)
    for i in (1, 3):
        assert out[i].doc["runs"][0]["seed"] == seeds[i]
        same_grasp(out[i], graspkit.synthesize(str(BEAN), seed=seeds[i]))


def test_settings_and_plugins(client: graspkit.Client) -> None:
    fields = {f["name"]: f for f in client.settings()}
    assert fields["contacts"]["default"] == 3 and fields["contacts"]["low"] == 2
    assert fields["mu"]["help"] == graspkit.settings.SPECS["mu"].help
    assert "workers" not in fields  # the service decides it
    assert "l1" in {p["name"] for p in client.plugins()["quality"]}


# --------------------------------------------------------------------------- jobs and workers


@pytest.mark.slow
def test_job_polled_to_done(client: graspkit.Client, local: graspkit.Result) -> None:
    job = client.submit("bean.off", seed=5)
    assert client.job(job)["status"] in ("queued", "running", "done")
    same_grasp(client.wait(job, timeout=300), local)
    state = client.job(job)
    assert state["status"] == "done" and state["progress"]["runs_done"] == state["progress"]["runs_total"] == 1


@pytest.mark.slow
def test_job_cancelled_frees_its_worker(client: graspkit.Client, http) -> None:
    job = client.submit("bean.off", **LONG)
    busy = wait_busy(http)
    end = time.monotonic() + 120
    while (progress := client.job(job)["progress"])["runs_done"] < 1:  # progress is reported while it runs
        assert time.monotonic() < end
        time.sleep(0.1)
    assert progress["runs_total"] == LONG["restarts"] and progress["best_q"] > 0
    state = client.cancel(job)
    assert state["status"] == "cancelled"
    with pytest.raises(graspkit.GraspkitError, match="cancelled"):
        client.wait(job)
    pids = [w["pid"] for w in http.get("/v1/health").json()["workers"]]
    assert not set(busy) & set(pids)  # the worker that ran it was stopped
    wait_workers(http, 2)
    assert client.synthesize("bean.off", seed=5).grasp.quality > 0


@pytest.mark.slow
def test_killed_worker_fails_only_its_request(client: graspkit.Client, http, local: graspkit.Result) -> None:
    wait_workers(http, 2)
    replaced = http.get("/v1/health").json()["replaced"]
    answer: dict[str, httpx.Response] = {}
    t = threading.Thread(target=lambda: answer.setdefault("r", http.post("/v1/grasps", json={
        "mesh": {"path": "bean.off"}, "settings": LONG})))  # fmt: skip
    t.start()
    pid = wait_busy(http)[0]
    other = client.submit("bean.off", seed=5)  # runs on the other worker while the first dies
    os.kill(pid, signal.SIGKILL)
    t.join(60)
    r = answer["r"]
    assert r.status_code == 500
    assert f"worker process {pid} was killed by signal 9" in r.json()["error"]
    same_grasp(client.wait(other, timeout=300), local)
    same_grasp(client.synthesize("bean.off", seed=5), local)
    wait_workers(http, 2)
    health = http.get("/v1/health").json()
    assert health["replaced"] == replaced + 1 and pid not in [w["pid"] for w in health["workers"]]


@pytest.mark.slow
def test_a_client_that_disconnects_cancels_its_search(server: str, http) -> None:
    wait_workers(http, 2)
    replaced = http.get("/v1/health").json()["replaced"]
    with httpx.Client(base_url=server, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=3) as impatient:
        with pytest.raises(httpx.ReadTimeout):
            impatient.post("/v1/grasps", json={"mesh": {"path": "bean.off"}, "settings": LONG})
    end = time.monotonic() + 30
    while http.get("/v1/health").json()["replaced"] == replaced:  # its worker was stopped, not left searching
        assert time.monotonic() < end, "the search went on after its client left"
        time.sleep(0.2)
    wait_workers(http, 2)


def test_memory_cache_is_least_recently_used_within_its_bytes() -> None:
    from graspkit.serve.worker import Entry, MeshCache, nbytes

    assert nbytes([np.zeros(10)], {"a": np.zeros((2, 5), dtype=np.float32)}) == 80 + 40
    cache = MeshCache(limit=250)
    for key in "abc":
        cache.put((key,), Entry(key, None, None, None, nbytes=100))
    assert list(cache.entries) == [("b",), ("c",)]  # a out: 300 bytes do not fit in 250
    assert cache.get(("b",)) is not None
    cache.put(("d",), Entry("d", None, None, None, nbytes=100))
    assert list(cache.entries) == [("b",), ("d",)]  # c was the least recently used
    cache.put(("e",), Entry("e", None, None, None, nbytes=1000))
    assert list(cache.entries) == [("e",)]  # one entry over the limit is kept alone


# --------------------------------------------------------------------------- hostile payloads


@pytest.mark.parametrize(
    ("path", "code", "reason"),
    [
        ("../secret.off", 403, "'..' is not allowed"),
        ("sub/../../secret.off", 403, "'..' is not allowed"),
        ("/etc/passwd", 403, "outside every --mesh-root"),
        ("out.off", 403, "a symlink out"),
        ("fifo.off", 400, "not a regular file"),
        ("folder.off", 400, "not a regular file"),
        ("nothere.off", 404, "no such file"),
    ],
)
def test_paths_outside_the_root_are_refused(http, path: str, code: int, reason: str) -> None:
    r = http.post("/v1/grasps", json={"mesh": {"path": path}})
    assert r.status_code == code, r.text
    assert r.json()["error"].startswith(f"{path}: ") and reason in r.json()["error"]


def test_a_symlink_inside_the_root_is_followed(http) -> None:
    r = http.post("/v1/grasps", json={"mesh": {"path": "inside.off"}, "settings": {"levels": 1, "fingertip": False}})
    assert r.status_code == 200, r.text


def test_huge_upload_is_413(http) -> None:
    big = b"OFF\n" + b"0 0 0\n" * 400_000  # 2.4 MB against a 1 MB limit
    r = http.post("/v1/grasps", files={"file": ("big.off", big)})
    assert r.status_code == 413 and "--max-upload-mb" in r.json()["error"]

    def chunks():  # no Content-Length: refused while streaming
        for _ in range(40):
            yield b"x" * 65536

    r = http.post("/v1/grasps", content=chunks(), headers={"Content-Type": "application/json"})
    assert r.status_code == 413


def test_malformed_and_wrong_types(http) -> None:
    r = http.post("/v1/grasps", content=b'{"mesh": {"path": "bean.off"', headers={"Content-Type": "application/json"})
    assert r.status_code == 400 and r.json()["error"].startswith("body: not valid JSON")
    r = http.post("/v1/grasps", json={"mesh": {"path": "bean.off"}, "settings": {"contacts": "three"}})
    assert r.status_code == 422
    with pytest.raises(graspkit.GraspkitError) as exc:
        graspkit.Settings.of({"contacts": "three"}).check()
    assert r.json()["error"] == str(exc.value)  # the CLI's line
    r = http.post("/v1/grasps", json={"mesh": {"path": "bean.off"}, "settings": {"mu": -1}})
    assert r.status_code == 422 and r.json()["error"].startswith("mu: ")
    r = http.post("/v1/grasps", json={"mesh": {"path": "bean.off"}, "settings": {"colour": 1}})
    assert r.status_code == 422 and r.json()["error"].startswith("colour: unknown setting")
    r = http.post("/v1/grasps", json={"mesh": {"vertices": [[0, 0, "a"]], "faces": [[0, 1, 2]]}})
    assert r.status_code == 422 and r.json()["error"].startswith("mesh.vertices: ")
    r = http.post("/v1/grasps", json={"mesh": {"vertices": [[0, 0, 0]] * 3, "faces": [[0, 1.5, 2]]}})
    assert r.status_code == 422 and r.json()["error"].startswith("mesh.faces: ")
    r = http.post("/v1/grasps", json={"mesh": "bean.off"})
    assert r.status_code == 422 and r.json()["error"].startswith("mesh: ")
    r = http.post("/v1/grasps", json={"mesh": {"path": "bean.off"}, "settings": {"quality": "no-such-metric"}})
    assert r.status_code == 422 and "no-such-metric" in r.json()["error"]
    r = http.post("/v1/grasps", json={"mesh": {"path": "bean.off"}, "settings": {"options": {"quality": {"nope": 1}}}})
    assert r.status_code == 422 and "nope" in r.json()["error"]
    r = http.get("/v1/grasps")
    assert r.status_code == 405 and r.json()["error"] == "GET /v1/grasps: Method Not Allowed"
    r = http.post("/v1/grasps", json={"mesh": {"path": "bean.off"}, "settings": {"workers": 4}})
    assert r.status_code == 422 and r.json()["error"].startswith("workers: ")


def test_bad_mesh_is_400_with_the_cli_reason(http, client: graspkit.Client, tmp_path: Path) -> None:
    bad = tmp_path / "bad.off"
    bad.write_bytes(b"OFF\n3 1 0\n0 0 0\n1 0 0\n")
    with pytest.raises(graspkit.GraspkitError) as cli:
        graspkit.load(str(bad))
    r = http.post("/v1/grasps", files={"file": ("bad.off", bad.read_bytes())})
    assert r.status_code == 400, r.text
    assert r.json()["error"] == str(cli.value).replace(str(bad), "bad.off")  # the CLI's reason, the upload's name
    with pytest.raises(graspkit.GraspkitError) as served:
        client.synthesize(("not", "arrays"))
    assert "mesh.vertices" in str(served.value)


def test_token_required(server: str) -> None:
    with httpx.Client(base_url=server) as anon:
        r = anon.get("/v1/health")
        assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
        r = anon.post("/v1/grasps", json={"mesh": {"path": "bean.off"}}, headers={"Authorization": "Bearer nope"})
        assert r.status_code == 401 and "token" in r.json()["error"]
    with pytest.raises(graspkit.GraspkitError, match="bearer token"):
        graspkit.Client(server, token="wrong-token").plugins()


def test_non_loopback_host_needs_a_token() -> None:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    r = subprocess.run([sys.executable, "-m", "graspkit", "serve", "--host", "0.0.0.0"], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=60)  # fmt: skip
    assert r.returncode == 2 and "--token-file" in r.stderr and "Traceback" not in r.stderr
    assert r.stderr.count("\n") == 1


# --------------------------------------------------------------------------- time limit and shutdown


@pytest.mark.slow
def test_timeout_then_sigterm_exits_0() -> None:
    proc, url = start("--workers", "1", "--timeout", "4", "--grace", "0.5", "--mesh-root", str(REPO / "meshes"))
    try:
        with httpx.Client(base_url=url, timeout=120) as http:
            first = http.get("/v1/health").json()["workers"][0]["pid"]
            t0 = time.monotonic()
            r = http.post("/v1/grasps", json={"mesh": {"path": "bean.off"}, "settings": LONG})
            assert r.status_code == 504 and "--timeout" in r.json()["error"]
            assert time.monotonic() - t0 < 30
            wait_workers(http, 1)
            assert http.get("/v1/health").json()["workers"][0]["pid"] != first  # recycled
            answer: dict[str, httpx.Response] = {}
            t = threading.Thread(target=lambda: answer.setdefault("r", http.post("/v1/grasps", json={
                "mesh": {"path": "bean.off"}, "settings": LONG})))  # fmt: skip
            t.start()
            pid = wait_busy(http)[0]
            job = http.post("/v1/jobs", json={"mesh": {"path": "bean.off"}, "settings": LONG}).json()["id"]
            assert http.get(f"/v1/jobs/{job}").json()["status"] == "queued"  # the one worker is busy
            proc.send_signal(signal.SIGTERM)
            t.join(60)  # the running search gets its grace period, then its request is answered (before --timeout)
            assert answer["r"].status_code == 503 and "shutting down" in answer["r"].json()["error"]
        assert proc.wait(60) == 0
        time.sleep(0.5)
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    finally:
        stop(proc)


def test_certify_answers_the_librarys_certificate(client, http):
    from graspkit import shapes

    v, f = shapes.bean(0)
    opts = {"reach": 0.3, "levels": 1, "top_faces": 10, "fingertip": False, "cache": False}
    served = client.certify((v, f), gap=0.0, **opts)
    local = graspkit.certify((v, f), gap=0.0, **opts)
    a, b = served.doc["certificate"], local.doc["certificate"]
    assert a["proven_optimal"] and a["exhausted"] and a["gap"] == 0.0  # small enough to close exactly
    assert a["best"] == pytest.approx(b["best"], abs=1e-12) and a["upper_bound"] == pytest.approx(
        b["upper_bound"], abs=1e-12
    )
    assert list(served.grasp.faces) == list(local.grasp.faces)
    bad = http.post(
        "/v1/certify", json={"mesh": {"vertices": v.tolist(), "faces": f.tolist()}, "certify": {"gap": 1.5}}
    )
    assert bad.status_code == 422 and bad.json()["source"] == "certify.gap"
    bad = http.post(
        "/v1/certify", json={"mesh": {"vertices": v.tolist(), "faces": f.tolist()}, "certify": {"budget": 1}}
    )
    assert bad.status_code == 422 and bad.json()["source"] == "certify.budget"
