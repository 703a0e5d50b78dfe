"""`graspkit batch` on real Dask clusters: a LocalCluster of 2 worker processes, and a `dask
scheduler` + `dask worker` pair started as separate processes that `--scheduler` connects to.

The folder holds good meshes, a garbage file and (through a manifest override) a mesh whose
search cannot finish before --timeout; one worker is killed mid-batch. Timings are never asserted.
"""

from __future__ import annotations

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
from graspkit import files, shapes
from graspkit.batching import batch, inputs, store
from graspkit.errors import GraspkitError
from graspkit.result import Result

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parent.parent
OPTS = {"levels": 2, "fingertip": False}  # small hierarchies, no fingertip checks: fast
CLI_OPTS = ["--levels", "2", "--no-collision"]
GOOD = {"bean": shapes.bean(2), "sphere": shapes.icosphere(2), "box": shapes.box(divisions=3), "bean3": shapes.bean(3),
        "sphere3": shapes.icosphere(3), "longbox": shapes.box((2.0, 1.0, 0.6), divisions=4)}  # fmt: skip
SPHERES = ("sphere", "sphere3")  # no force-closed grasp within r = 0.5 on a sphere: status no-grasp
TIMEOUT = 20.0  # the slow mesh's 100000 restarts take far longer; every good mesh far less


def env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("dataset")
    folder = root / "meshes"
    (folder / "sub").mkdir(parents=True)
    for i, (name, (v, f)) in enumerate(GOOD.items()):
        shapes.write_off(str(folder / ("sub" if i % 2 else ".") / f"{name}.off"), v, f)
    (folder / "bad.off").write_text("this is not a mesh\n")
    (folder / "notes.txt").write_text("not a mesh format: ignored\n")
    shapes.write_off(str(root / "slow.off"), *shapes.bean(2))
    manifest = root / "slow.jsonl"
    manifest.write_text('# a mesh with a search far longer than --timeout\n{"path": "slow.off", "restarts": 100000}\n')
    return folder, manifest


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None, silence_logs=50)  # fmt: skip
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


def by_name(rows):
    return {os.path.splitext(os.path.basename(r["path"]))[0]: r for r in rows}


def kill_a_busy_worker(client, done: threading.Event) -> int | None:
    """SIGKILL the process of a worker while it runs a good mesh's task; its pid, or None."""
    while not done.is_set():
        for addr, keys in client.processing().items():
            if any("slow" not in str(k) and "bad" not in str(k) for k in keys):
                pid = client.run(os.getpid, workers=[addr])[addr]
                time.sleep(0.3)  # inside the search by now
                os.kill(pid, signal.SIGKILL)
                return pid
        time.sleep(0.05)
    return None


def test_batch_isolates_failures_survives_a_killed_worker_and_resumes(dataset, client, tmp_path):
    folder, manifest = dataset
    out = tmp_path / "out"
    cache = tmp_path / "cache"
    kw = dict(client=client, timeout=TIMEOUT, cache_dir=cache, **OPTS)
    done = threading.Event()
    killed: list[int | None] = []
    killer = threading.Thread(target=lambda: killed.append(kill_a_busy_worker(client, done)))
    killer.start()
    try:
        rows = batch([folder, manifest], out, **kw)
    finally:
        done.set()
        killer.join()
    assert killed and killed[0] is not None, "no worker was killed mid-batch"
    got = by_name(rows)
    assert set(got) == {*GOOD, "bad", "slow"}
    for name in GOOD:
        row = got[name]
        assert row["status"] in ("ok", "no-grasp"), row
        res = Result.from_json(out / "results" / f"{row['name']}.json")  # complete and checked
        # ok exactly when the best grasp is force-closed and reachable (a sphere has no grasp within r = 0.5)
        assert row["status"] == ("ok" if res.grasp.force_closed and res.grasp.reachable else "no-grasp"), row
        assert (row["status"] == "ok") == (name not in SPHERES), row
        assert res.doc["batch"]["content_hash"] == store.content_hash(row["path"])
        assert res.grasp.quality == pytest.approx(row["Q"])
    assert got["bad"]["status"] == "failed" and "bad.off" in got["bad"]["error"] and "OFF" in got["bad"]["error"]
    assert got["slow"]["status"] == "timeout" and "timed out after 20 s" in got["slow"]["error"]
    assert "\n" not in got["bad"]["error"] + got["slow"]["error"]
    assert not (out / "results" / f"{got['slow']['name']}.json").exists()
    assert not [p for p in (out / "results").iterdir() if p.name.startswith(".graspkit-")]
    summary = (out / "summary.csv").read_text().splitlines()
    assert summary[0].startswith("name,path,content_hash,faces,status,error,Q,R,objective,force_closed,reachable")
    assert len(summary) == 1 + len(GOOD) + 2

    # a rerun does nothing new: every mesh, the failures too, comes from the earlier outcome;
    # it removes the temporary file of a writer that died, and not a live process's
    dead_tmp, live_tmp = plant_temporary_files(out / "results")
    again = batch([folder, manifest], out, **kw)
    assert not dead_tmp.exists() and live_tmp.exists()
    live_tmp.unlink()
    assert all(r["reused"] for r in again)
    assert {r["name"]: r["status"] for r in again} == {r["name"]: r["status"] for r in rows}

    # delete two results: exactly those two are redone, with the same grasps
    gone = [got["bean"], got["box"]]
    for row in gone:
        (out / "results" / f"{row['name']}.json").unlink()
    third = by_name(batch([folder, manifest], out, **kw))
    assert {n for n, r in third.items() if not r["reused"]} == {"bean", "box"}
    for name in ("bean", "box"):
        assert third[name]["Q"] == got[name]["Q"]

    # the grasps equal `graspkit run`'s with the same seed and options
    for name in ("bean", "sphere3"):
        path = got[name]["path"]
        target = tmp_path / f"{name}-run.json"
        ran_cli = subprocess.run([sys.executable, "-m", "graspkit", "run", path, *CLI_OPTS, "-q", "--json", str(target)],
                                 env=env())  # fmt: skip
        assert ran_cli.returncode == (3 if name in SPHERES else 0)  # 3: a result, but no grasp within reach
        ran = json.loads(target.read_text())["grasp"]
        batch_doc = json.loads((out / "results" / f"{got[name]['name']}.json").read_text())
        assert batch_doc["grasp"]["faces"] == ran["faces"]
        assert batch_doc["grasp"]["quality"] == pytest.approx(ran["quality"], abs=1e-12)


def dead_pid() -> int:
    proc = subprocess.Popen(["true"])
    proc.wait()
    return proc.pid


def plant_temporary_files(folder: Path) -> tuple[Path, Path]:
    """A temporary result file of a process that no longer exists, and one of this (live) process."""
    dead = folder / f"{files.temp_prefix(dead_pid())}abc123.json"
    live = folder / f"{files.temp_prefix()}def456.json"
    for p in (dead, live):
        p.write_text('{"partial": ')
    return dead, live


def test_sweep_removes_only_temporary_files_of_writers_that_are_gone(tmp_path):
    st = store.Store(tmp_path / "out").create()
    res = Path(st.results)
    dead, live = plant_temporary_files(res)
    old = time.time() - files.STALE_AFTER - 60
    planted = {
        "dead": dead, "live": live,
        "other-host-fresh": res / f"{files.TEMP_PREFIX}{os.getpid()}@elsewhere.example~aaaa.json",
        "other-host-old": res / f"{files.TEMP_PREFIX}{os.getpid()}@elsewhere.example~bbbb.json",
        "mkstemp-fresh": res / ".graspkit-k3j4h5g6.json", "mkstemp-old": Path(st.failures) / ".graspkit-z9y8x7w6.json",
        "summary-dead": Path(st.out) / f"{files.temp_prefix(dead_pid())}cccc.csv",
        "result-old": res / "m-12345678.json", "hidden-old": res / ".other-tool.json",
    }  # fmt: skip
    for name, p in planted.items():
        p.write_text("x")
        if name.endswith("-old"):
            os.utime(p, (old, old))
    removed = st.sweep()
    gone = {name for name, p in planted.items() if not p.exists()}
    assert gone == {"dead", "other-host-old", "mkstemp-old", "summary-dead"}
    assert sorted(removed) == sorted(str(planted[n]) for n in gone)
    assert st.sweep(pid=os.getpid()) == [str(live)] and not live.exists()  # one (reaped) process's files


def test_a_search_killed_mid_write_leaves_no_temporary_file(tmp_path, monkeypatch):
    from graspkit.batching import task

    mesh = tmp_path / "m.off"
    shapes.write_off(str(mesh), *shapes.bean(2))
    st = store.Store(tmp_path / "out").create()
    marker = tmp_path / "writing"

    def stuck_dumps(obj, *args, **kw):  # the result document's write never ends (the forked child)
        if kw.get("indent") == 2:
            marker.write_text("\n".join(sorted(os.listdir(st.results))))
            time.sleep(600)
        return json.dumps(obj, *args, **kw)

    monkeypatch.setattr(task, "json", type("J", (), {"dumps": staticmethod(stuck_dumps), "loads": json.loads}))
    row = task.run(task.Spec(str(mesh), "m", str(mesh), graspkit.Settings(**OPTS), st.out, timeout=15.0))
    assert row["status"] == "timeout", row
    assert marker.exists(), "the search did not reach the write before the timeout"
    assert marker.read_text().startswith(files.TEMP_PREFIX)  # it was killed with a temporary file open
    assert os.listdir(st.results) == []


def test_changed_parameter_reruns_only_the_affected_meshes(dataset, client, tmp_path):
    folder, _ = dataset
    a, b = folder / "bean.off", folder / "box.off"
    manifest = tmp_path / "m.csv"
    manifest.write_text(f"path,reach,contacts\n{a},,\n{b},0.6,\n")
    out = tmp_path / "out"
    first = by_name(batch(manifest, out, client=client, **OPTS))
    assert all(r["status"] == "ok" and not r["reused"] for r in first.values())
    manifest.write_text(f"path,reach,contacts\n{a},,\n{b},0.7,\n")  # only box's reach changes
    second = by_name(batch(manifest, out, client=client, **OPTS))
    assert {n for n, r in second.items() if not r["reused"]} == {"box"}
    doc = json.loads((out / "results" / f"{second['box']['name']}.json").read_text())
    assert doc["params"]["reach"] == 0.7
    third = by_name(batch(manifest, out, client=client, **{**OPTS, "seed": 3}))  # a global change: all
    assert not any(r["reused"] for r in third.values())


def needs(module: str):
    """The optional `graspkit[parquet]` packages: skipped where not installed, required on CI."""
    if os.environ.get("CI"):
        return __import__(module)
    return pytest.importorskip(module, reason="pip install graspkit[parquet]")


def test_dataframe_and_parquet_summary(dataset, client, tmp_path):
    import csv

    pd = needs("pandas")
    needs("pyarrow")
    import pyarrow.parquet as pq

    folder, _ = dataset
    out = tmp_path / "out"
    df = batch(folder, out, client=client, frame=True, **OPTS)
    assert isinstance(df, pd.DataFrame) and tuple(df.columns) == store.COLUMNS and len(df) == len(GOOD) + 1
    rows = batch(folder, out, client=client, **OPTS)  # the same rows, reused, as dicts
    assert all(r["reused"] for r in rows)
    assert df["name"].tolist() == [r["name"] for r in rows]
    assert df["status"].tolist() == [r["status"] for r in rows]
    assert sorted(df["status"]) == ["failed", *["no-grasp"] * len(SPHERES), *["ok"] * (len(GOOD) - len(SPHERES))]
    ok = df[df["status"] == "ok"]
    assert ok["Q"].tolist() == [r["Q"] for r in rows if r["status"] == "ok"]
    assert pd.isna(df.loc[df["status"] == "failed", "Q"]).all()

    table = pq.read_table(out / "summary.parquet")
    assert tuple(table.column_names) == store.COLUMNS
    parquet = table.to_pylist()
    with open(out / "summary.csv", newline="") as fh:
        text = list(csv.DictReader(fh))
    assert [r["name"] for r in parquet] == [r["name"] for r in text] == [r["name"] for r in rows]
    for p, c, r in zip(parquet, text, rows, strict=True):
        assert p["status"] == c["status"] == r["status"] and p["key"] == c["key"] == r["key"]
        assert p["reused"] is True and p["faces"] == r["faces"]
        if r["status"] in ("ok", "no-grasp"):  # both have a result: its Q (0 without force closure)
            assert p["Q"] == r["Q"] and float(c["Q"]) == pytest.approx(r["Q"], rel=1e-5, abs=1e-12)
        else:
            assert p["Q"] is None and c["Q"] == "" and "bad.off" in p["error"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_cli_on_a_dask_scheduler_and_worker_started_by_hand(dataset, tmp_path):
    folder, _ = dataset
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    dask = str(Path(sys.executable).with_name("dask"))
    logs = open(tmp_path / "dask.log", "w")  # noqa: SIM115
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=logs, stderr=logs, env=env())]  # fmt: skip
    try:
        procs.append(subprocess.Popen([dask, "worker", address, "--nthreads", "1", "--nworkers", "2",
                                       "--no-dashboard", "--host", "127.0.0.1"], stdout=logs, stderr=logs, env=env()))  # fmt: skip
        from distributed import Client

        with Client(address, timeout="60s") as c:
            c.wait_for_workers(2, timeout=120)
        out = tmp_path / "out"
        cmd = [sys.executable, "-m", "graspkit", "batch", str(folder), "-o", str(out), "--scheduler", address,
               *CLI_OPTS, "--seed", "1"]  # fmt: skip
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env(), timeout=600)
        assert proc.returncode == 1, proc.stderr  # the bad mesh failed; everything else is ok
        assert "1 failed" in proc.stderr and f"{len(SPHERES)} no-grasp, {len(GOOD) - len(SPHERES)} ok" in proc.stderr
        assert "meshes/min" in proc.stderr and "median Q" in proc.stderr
        rows = (out / "summary.csv").read_text().splitlines()
        assert len(rows) == 1 + len(GOOD) + 1
        again = subprocess.run(cmd, capture_output=True, text=True, env=env(), timeout=600)
        assert f"{len(GOOD) + 1} already done, 0 to run" in again.stderr
        for p in procs:  # graspkit did not own the cluster: it is still up
            assert p.poll() is None
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
        logs.close()


def test_manifest_errors_name_file_and_line(tmp_path):
    mesh = tmp_path / "a.off"
    shapes.write_off(str(mesh), *shapes.icosphere(1))
    cases = {
        "unknown.csv": ("path,reach,colour\na.off,0.5,red\n", "unknown.csv:2", "colour"),
        "value.csv": ("path,contacts\na.off,three\n", "value.csv:2", "contacts"),
        "range.jsonl": (
            '{"path": "a.off"}\n\n{"path": "a.off", "contacts": 1}\n',
            "range.jsonl:3",
            "contacts: must be",
        ),
        "nopath.jsonl": ('{"reach": 0.3}\n', "nopath.jsonl:1", "no 'path'"),
        "json.jsonl": ("{not json\n", "json.jsonl:1", "not valid JSON"),
        "workers.csv": ("path,workers\na.off,4\n", "workers.csv:2", "workers"),
    }
    for name, (text, where, what) in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(GraspkitError) as err:
            inputs.discover([tmp_path / name])
        assert str(err.value).startswith(f"{tmp_path / where}:") and what in str(err.value), str(err.value)
    (tmp_path / "ok.csv").write_text("path,finger-radius,no_collision\na.off,0.1,yes\n")
    (job,) = inputs.discover([tmp_path / "ok.csv"])
    assert job.overrides == {"finger_radius": 0.1, "fingertip": False} and job.path == str(mesh)
    with pytest.raises(GraspkitError, match="no such file"):
        inputs.discover([tmp_path / "missing"])


def test_names_and_keys_are_stable(tmp_path):
    a = tmp_path / "x" / "m.off"
    b = tmp_path / "y" / "m.off"
    assert store.result_name(str(a)) == store.result_name(str(a)) != store.result_name(str(b))
    s = graspkit.Settings()
    assert store.key("h", s) == store.key("h", s.replace(workers=3, cache=False))
    assert store.key("h", s) != store.key("h", s.replace(reach=0.4)) != store.key("g", s)


class Boom:
    """An initializer plugin that raises."""

    name = "boom"

    def __call__(self, level, contacts, rng, objective):
        raise RuntimeError("the plugin broke")


class Crash:
    """An initializer plugin whose process dies (as a segfault or the OOM killer would end it)."""

    name = "crash"

    def __call__(self, level, contacts, rng, objective):
        os.kill(os.getpid(), signal.SIGKILL)


def test_task_turns_a_plugin_exception_into_a_row_and_a_dead_search_into_a_retryable_error(tmp_path):
    from graspkit.batching import task

    mesh = tmp_path / "m.off"
    shapes.write_off(str(mesh), *shapes.bean(2))
    st = store.Store(tmp_path / "out").create()
    base = graspkit.Settings(**OPTS)
    spec = task.Spec(str(mesh), "m", str(mesh), base.replace(init=Boom()), st.out)
    row = task.run(spec)
    assert row["status"] == "failed" and "the plugin broke" in row["error"] and "m.off" in row["error"]
    assert (tmp_path / "out" / "failures" / "m.json").exists() and not (
        tmp_path / "out" / "results" / "m.json"
    ).exists()
    with pytest.raises(task.SearchCrashed, match="killed by SIGKILL"):
        task.run(task.Spec(str(mesh), "m", str(mesh), base.replace(init=Crash()), st.out))
    ok = task.run(task.Spec(str(mesh), "m", str(mesh), base, st.out))
    assert ok["status"] == "ok" and not (tmp_path / "out" / "failures" / "m.json").exists()


class RecordsThreads:
    """Random starts; first writes the search process's thread limits to `path`."""

    name = "records-threads"

    def __init__(self, path):
        self.path = path

    def __call__(self, level, contacts, rng, objective):
        import open3d
        from threadpoolctl import threadpool_info

        from graspkit.initialize import Random

        pools = [p["num_threads"] for p in threadpool_info()]
        Path(self.path).write_text(json.dumps({"open3d": open3d.utility.get_max_threads(), "pools": pools}))
        return Random()(level, contacts, rng, objective)


def test_the_search_process_is_single_threaded(tmp_path):
    from graspkit.batching import task

    mesh = tmp_path / "m.off"
    shapes.write_off(str(mesh), *shapes.bean(2))
    st = store.Store(tmp_path / "out").create()
    record = tmp_path / "threads.json"
    row = task.run(task.Spec(str(mesh), "m", str(mesh), graspkit.Settings(**OPTS, init=RecordsThreads(record)), st.out))
    assert row["status"] == "ok", row
    seen = json.loads(record.read_text())
    assert seen["open3d"] == 1 and seen["pools"] and set(seen["pools"]) == {1}, seen
    assert row["cpu_seconds"] > 0


class KillsItsWorkerOn48Faces:
    """Random starts, but on a 48-face mesh it kills the Dask worker running it (every time)."""

    name = "kills-worker"

    def __call__(self, level, contacts, rng, objective):
        from graspkit.initialize import Random

        if level.n_faces == 48:
            os.kill(os.getppid(), signal.SIGKILL)  # the forked search's parent: the Dask worker
            time.sleep(60)
        return Random()(level, contacts, rng, objective)


def test_own_local_cluster_a_worker_dying_every_time_is_a_crashed_row(tmp_path):
    folder = tmp_path / "meshes"
    folder.mkdir()
    shapes.write_off(str(folder / "poison.off"), *shapes.box(divisions=2))  # 48 faces
    for name in ("bean", "sphere"):
        shapes.write_off(str(folder / f"{name}.off"), *GOOD[name])
    rows = by_name(batch(folder, tmp_path / "out", workers=2, retries=1, init=KillsItsWorkerOn48Faces(),
                                  memory_limit="2GB", **OPTS))  # fmt: skip
    assert rows["poison"]["status"] == "crashed" and "worker died" in rows["poison"]["error"]
    assert rows["bean"]["status"] == "ok" and rows["sphere"]["status"] == "no-grasp"  # no grasp within r = 0.5
