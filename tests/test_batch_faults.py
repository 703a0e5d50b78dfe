"""`graspkit batch` on hostile inputs and interrupted: named failures, no hangs, nothing run after a stop.

The file-level tests need no cluster. The others use real Dask processes: the batch's own
LocalCluster, or a `dask scheduler` and a `dask worker` started here on 127.0.0.1.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

import graspkit
from graspkit import shapes
from graspkit.batching import _workers, inputs, store
from graspkit.errors import GraspkitError
from graspkit.settings import Settings

REPO = Path(__file__).resolve().parent.parent
OPTS = {"levels": 2, "fingertip": False}


def env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}


def finishes(fn, seconds: float = 20.0):
    """fn()'s value; fails (instead of hanging the suite) when it has not returned within `seconds`."""
    box: dict[str, object] = {}

    def target() -> None:
        try:
            box["value"] = fn()
        except BaseException as exc:  # noqa: BLE001 (re-raised below)
            box["error"] = exc

    t = threading.Thread(target=target, daemon=True)
    t.start()
    t.join(seconds)
    assert not t.is_alive(), f"still running after {seconds} s (a hang)"
    if "error" in box:
        raise box["error"]  # type: ignore[misc]
    return box.get("value")


@pytest.fixture
def hostile(tmp_path):
    """A folder with one good mesh, a FIFO, links to /dev/zero and /dev/urandom, a link loop and a loop of folders."""
    folder = tmp_path / "meshes"
    folder.mkdir()
    shapes.write_off(str(folder / "good.off"), *shapes.bean(2))
    os.mkfifo(folder / "pipe.off")
    os.symlink("/dev/zero", folder / "zero.stl")
    os.symlink("/dev/urandom", folder / "random.ply")
    os.symlink(folder / "loop-b.off", folder / "loop-a.off")
    os.symlink(folder / "loop-a.off", folder / "loop-b.off")
    os.symlink(folder, folder / "again")  # a folder that contains itself
    return folder


def test_discover_names_every_unreadable_file_without_opening_it(hostile):
    jobs = {os.path.basename(j.path): j for j in finishes(lambda: inputs.discover([hostile]))}
    assert sorted(jobs) == ["good.off", "loop-a.off", "loop-b.off", "pipe.off", "random.ply", "zero.stl"]
    assert jobs["good.off"].problem is None
    assert "named pipe" in jobs["pipe.off"].problem
    assert "character device" in jobs["zero.stl"].problem and "character device" in jobs["random.ply"].problem
    assert "symbolic links" in jobs["loop-a.off"].problem
    fifo_input = finishes(lambda: inputs.discover([hostile / "pipe.off"]))
    assert len(fifo_input) == 1 and "named pipe" in fifo_input[0].problem


def test_a_fifo_or_device_named_as_a_manifest_is_refused(hostile, tmp_path):
    os.mkfifo(tmp_path / "list.csv")
    with pytest.raises(GraspkitError, match="named pipe"):
        finishes(lambda: inputs.discover([tmp_path / "list.csv"]))
    os.symlink("/dev/zero", tmp_path / "zero.jsonl")
    with pytest.raises(GraspkitError, match="character device"):
        finishes(lambda: inputs.discover([tmp_path / "zero.jsonl"]))


def test_a_csv_path_with_a_newline_is_refused_not_shortened(tmp_path):
    shapes.write_off(str(tmp_path / "a.off"), *shapes.icosphere(1))
    manifest = tmp_path / "m.csv"
    with open(manifest, "w", newline="") as fh:
        csv.writer(fh).writerows([["path", "reach"], ["a\n.off", "0.4"]])
    with pytest.raises(GraspkitError, match=r"m\.csv:2: .*control character"):
        inputs.discover([manifest])
    with open(manifest, "w", newline="") as fh:  # the same file without the newline is fine
        csv.writer(fh).writerows([["path", "reach"], ["a.off", "0.4"]])
    (job,) = inputs.discover([manifest])
    assert job.path == str(tmp_path / "a.off") and job.overrides == {"reach": 0.4}


def test_jsonl_manifests_nested_too_deeply_or_with_nested_values_are_one_line_errors(tmp_path):
    shapes.write_off(str(tmp_path / "a.off"), *shapes.icosphere(1))
    manifest = tmp_path / "m.jsonl"
    manifest.write_text('{"path": "a.off"}\n' + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(GraspkitError, match=r"m\.jsonl:2: not usable JSON \(nested too deeply\)"):
        inputs.discover([manifest])
    manifest.write_text('{"path": "a.off", "quality": {"name": "l1"}}\n')
    with pytest.raises(GraspkitError, match=r"m\.jsonl:1: quality: a value must be a string, number or boolean"):
        inputs.discover([manifest])
    manifest.write_text('{"path": "a.off", "seed": ' + "9" * 5000 + "}\n")
    with pytest.raises(GraspkitError, match=r"m\.jsonl:1: not usable JSON"):
        inputs.discover([manifest])


def _result_doc(name: str, path: str, digest: str, settings: Settings, force_closed: bool = True) -> dict:
    """A real result of `path` (graspkit.synthesize) with the batch section a batch adds."""
    doc = graspkit.synthesize(path, settings, cache=False).doc
    doc["grasp"]["force_closed"] = force_closed
    st = os.stat(path)
    doc["batch"] = {"name": name, "path": path, "content_hash": digest, "size": st.st_size, "mtime_ns": st.st_mtime_ns,
                    "key": store.key(digest, settings), "worker": "w", "seconds": 1.0}  # fmt: skip
    return doc


def test_resume_ignores_fifos_devices_and_tampered_records_and_recomputes(tmp_path):
    mesh = tmp_path / "a.off"
    shapes.write_off(str(mesh), *shapes.icosphere(1))
    s = Settings(levels=1, fingertip=False)
    st = store.Store(tmp_path / "out").create()
    name = store.result_name(str(mesh))
    digest = store.content_hash(str(mesh))
    good = _result_doc(name, str(mesh), digest, s)
    target = Path(st.result_path(name))
    target.write_text(json.dumps(good))
    row = st.previous(name, str(mesh), s, None, False)
    assert row is not None and row["reused"] and row["Q"] == good["grasp"]["quality"]

    tampered = []
    for change in (lambda d: d.pop("grasp"), lambda d: d["grasp"].update(quality=float("nan")),
                   lambda d: d["grasp"].update(quality="0.2"), lambda d: d["mesh"].update(faces_per_level="abc"),
                   lambda d: d["batch"].update(content_hash=7), lambda d: d["batch"].pop("key")):  # fmt: skip
        doc = json.loads(json.dumps(good))
        change(doc)
        tampered.append(json.dumps(doc, allow_nan=True))
    tampered += ["[" * 100_000 + "]" * 100_000, '{"grasp": ' + "1" * 5000 + "}", "not json", '{"grasp": NaN}']
    for text in tampered:
        target.write_text(text)
        st.damaged.clear()
        assert finishes(lambda: st.previous(name, str(mesh), s, None, False)) is None, text[:80]
        assert st.damaged == [str(target)], text[:80]
    for make in (lambda p: os.mkfifo(p), lambda p: os.symlink("/dev/zero", p), lambda p: os.symlink(mesh, p)):
        target.unlink()
        make(target)
        st.damaged.clear()
        assert finishes(lambda: st.previous(name, str(mesh), s, None, False)) is None
        assert st.damaged == [str(target)]


def test_a_result_without_a_force_closed_reachable_grasp_is_no_grasp_with_its_reason(tmp_path):
    mesh = tmp_path / "a.off"
    shapes.write_off(str(mesh), *shapes.icosphere(1))
    digest = store.content_hash(str(mesh))
    doc = _result_doc("a", str(mesh), digest, Settings(levels=1, fingertip=False), force_closed=False)
    row = store.row_of_result(doc)
    assert (row["status"], row["error"]) == (store.NO_GRASP, "no force-closed grasp found")
    doc["infeasible"] = {"reason": "every friction cone lies in one open half-space"}
    assert store.row_of_result(doc)["error"] == "every friction cone lies in one open half-space"
    doc["grasp"].update(force_closed=True, reachable=False, reachability=0.71)
    assert store.row_of_result(doc)["error"] == "no reachable force-closed grasp found (best R 0.71)"


def test_output_directory_problems_are_named_before_any_work(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(GraspkitError, match="exists and is not a directory"):
        store.Store(tmp_path / "file").create()
    with pytest.raises(GraspkitError, match="cannot create the output directory"):
        store.Store(tmp_path / "file" / "out").create()
    os.symlink(tmp_path / "file", tmp_path / "link")
    with pytest.raises(GraspkitError, match="exists and is not a directory"):
        store.Store(tmp_path / "link").create()


@pytest.fixture
def read_only_dir(tmp_path):
    """A directory on a read-only bind mount (root can write anywhere else), unmounted after."""
    src, target = tmp_path / "src", tmp_path / "ro"
    src.mkdir()
    target.mkdir()
    ok = subprocess.run(["mount", "--bind", str(src), str(target)], capture_output=True).returncode == 0
    if ok and subprocess.run(["mount", "-o", "remount,ro,bind", str(target)], capture_output=True).returncode != 0:
        subprocess.run(["umount", str(target)], capture_output=True)
        ok = False
    if not ok:
        pytest.skip("needs a read-only bind mount (mount --bind as root), which this machine refuses")
    try:
        yield target
    finally:
        subprocess.run(["umount", str(target)], capture_output=True)


def test_a_read_only_output_directory_is_one_line_error(read_only_dir, tmp_path):
    mesh = tmp_path / "a.off"
    shapes.write_off(str(mesh), *shapes.icosphere(1))
    for out, problem in ((read_only_dir / "sub", "cannot create the output directory (Read-only file system)"),
                         (read_only_dir, "the output directory is not writable (Read-only file system)")):  # fmt: skip
        p = subprocess.run([sys.executable, "-m", "graspkit", "batch", str(mesh), "--out", str(out)], env=env(),
                           capture_output=True, text=True, timeout=120)  # fmt: skip
        assert p.returncode == 2, p.stderr
        assert p.stderr.strip() == f"graspkit: error: {out}: {problem}", p.stderr


def test_workers_are_capped_at_the_cores_and_the_meshes_and_it_is_said():
    said: list[str] = []
    cores = os.cpu_count() or 1
    assert _workers(1000, 500, said.append) == min(cores, 500)
    assert said and "--workers 1000 capped" in said[0]
    said.clear()
    assert _workers(0, 1, said.append) == 1 and not said  # a default is not an ask
    assert _workers(1, 10, said.append) == 1 and not said


# --------------------------------------------------------------------------- with real Dask processes


@pytest.mark.slow
def test_batch_gives_failed_and_no_grasp_rows_and_never_hangs(hostile, tmp_path):
    shapes.write_off(str(hostile / "cap.off"), *shapes.spherical_cap())  # no force-closed grasp exists
    out = tmp_path / "out"
    (out / "results").mkdir(parents=True)
    os.mkfifo(out / "results" / (store.result_name(str(hostile / "good.off")) + ".json"))  # left in the way
    rows = finishes(lambda: graspkit.batch(hostile, out, workers=2, dashboard=False, **OPTS), 240)
    by = {os.path.basename(r["path"]): r for r in rows}
    assert by["good.off"]["status"] == store.OK and by["good.off"]["force_closed"]
    assert by["cap.off"]["status"] == store.NO_GRASP and "half-space" in by["cap.off"]["error"]
    for bad in ("pipe.off", "zero.stl", "random.ply", "loop-a.off", "loop-b.off"):
        assert by[bad]["status"] == store.FAILED and bad in by[bad]["error"], by[bad]
    with open(out / "summary.csv") as fh:
        summary = {os.path.basename(r["path"]): r["status"] for r in csv.DictReader(fh)}
    assert summary == {k: r["status"] for k, r in by.items()}
    table = graspkit.batching.table(rows)
    assert "1 no-grasp" in table and "1 ok" in table and "5 failed" in table


@pytest.mark.slow
def test_cli_exit_code_3_when_some_meshes_have_no_grasp(tmp_path):
    folder = tmp_path / "in"
    folder.mkdir()
    shapes.write_off(str(folder / "bean.off"), *shapes.bean(2))
    shapes.write_off(str(folder / "cap.off"), *shapes.spherical_cap())
    p = subprocess.run([sys.executable, "-m", "graspkit", "batch", str(folder), "--out", str(tmp_path / "out"), "-j", "1",
                        "--levels", "2", "--no-collision"], env=env(), capture_output=True, text=True, timeout=300)  # fmt: skip
    assert p.returncode == 3, p.stderr
    assert "1 no-grasp, 1 ok" in p.stderr and "no-grasp: no force-closed grasp exists" in p.stderr


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_an_unreachable_scheduler_is_a_one_line_error(tmp_path):
    shapes.write_off(str(tmp_path / "a.off"), *shapes.icosphere(1))
    port = free_port()  # nothing listens there
    p = subprocess.run([sys.executable, "-m", "graspkit", "batch", str(tmp_path / "a.off"), "--out", str(tmp_path / "o"),
                        "--scheduler", f"tcp://127.0.0.1:{port}"], env=env(), capture_output=True, text=True,
                       timeout=120)  # fmt: skip
    assert p.returncode == 2, p.stderr
    *before, line = p.stderr.strip().splitlines()
    assert "Traceback" not in p.stderr and all(b.startswith("graspkit: batch: ") for b in before), p.stderr
    assert line.startswith(f"graspkit: error: --scheduler: cannot connect to the Dask scheduler tcp://127.0.0.1:{port}")


@pytest.mark.slow
def test_a_script_without_a_main_guard_is_told_what_to_do(tmp_path):
    shapes.write_off(str(tmp_path / "a.off"), *shapes.icosphere(1))
    script = tmp_path / "unguarded.py"
    script.write_text(f"import graspkit\ngraspkit.batch({str(tmp_path / 'a.off')!r}, {str(tmp_path / 'o')!r}, "
                      "workers=1, dashboard=False, levels=1, fingertip=False)\n")  # fmt: skip
    p = subprocess.run([sys.executable, str(script)], env=env(), capture_output=True, text=True, timeout=240)
    assert p.returncode != 0
    assert 'if __name__ == "__main__":' in p.stderr and "GraspkitError" in p.stderr


@pytest.mark.slow
def test_interrupting_a_batch_on_a_scheduler_stops_its_searches(tmp_path):
    """SIGINT to `graspkit batch --scheduler`: exit 130, what was done and how to resume; no search goes on."""
    folder = tmp_path / "in"
    folder.mkdir()
    for i in range(4):
        shapes.write_off(str(folder / f"bean{i}.off"), *shapes.bean(3))
    port = free_port()
    sched = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port",
                              str(port), "--no-dashboard"], env=env(), stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)  # fmt: skip
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", f"tcp://127.0.0.1:{port}",
                               "--nworkers", "2", "--nthreads", "1", "--no-dashboard"], env=env(),
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    out = tmp_path / "out"
    try:
        batch = subprocess.Popen([sys.executable, "-m", "graspkit", "batch", str(folder), "--out", str(out),
                                  "--scheduler", f"tcp://127.0.0.1:{port}", "--restarts", "400", "--levels", "2",
                                  "--no-collision"], env=env(), stderr=subprocess.PIPE, text=True)  # fmt: skip
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and not _search_children(worker.pid):  # wait until searches run
            time.sleep(0.5)
        assert time.monotonic() < deadline, "no search started"
        batch.send_signal(signal.SIGINT)
        _, err = batch.communicate(timeout=60)
        assert batch.returncode == 130, err
        assert "interrupted: 0 of 4 mesh(es) done" in err and "run the same batch again to resume" in err, err
        time.sleep(3.0)  # the workers ask for the stop every second
        assert not _search_children(worker.pid), "searches still run after the batch was interrupted"
        written = sorted(os.listdir(out / "results"))
        time.sleep(5.0)
        assert sorted(os.listdir(out / "results")) == written == [], "results written after the interrupt"
    finally:
        for p in (worker, sched):
            p.terminate()
        for p in (worker, sched):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()


def _search_children(pid: int) -> list:
    """The forked search processes of the worker processes of the `dask worker` process `pid`.

    A search process is forked by a worker process, so it has its parent's command line (a
    worker's other helpers, such as multiprocessing's resource tracker, have their own).
    """
    import psutil

    found = []
    try:
        for w in psutil.Process(pid).children():
            for c in w.children():
                if c.status() != psutil.STATUS_ZOMBIE and c.cmdline() == w.cmdline():
                    found.append(c)
    except psutil.NoSuchProcess:
        pass
    return found
