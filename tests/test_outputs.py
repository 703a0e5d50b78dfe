"""Output paths with real files, links and signals: nothing graspkit did not write is replaced or
removed, links are never replaced, errors that would show after the search are refused before it,
and an interrupted write leaves no temporary files."""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from graspkit import files
from graspkit.errors import GraspkitError
from graspkit.report import check_out_dir, publish, remove_stale
from graspkit.shapes import bean, write_off

HAS_VTK = importlib.util.find_spec("vtk") is not None
ROOT = os.geteuid() == 0 if hasattr(os, "geteuid") else False
FAST = ["--levels", "1", "--top-faces", "60", "--workers", "1", "--no-collision"]


def cli(*args: str, timeout: float = 300, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "graspkit", *args], capture_output=True, text=True,
                          timeout=timeout, **kw)  # fmt: skip


@pytest.fixture
def mesh(tmp_path):
    path = tmp_path / "bean.off"
    write_off(str(path), *bean(1))
    return str(path)


@pytest.fixture
def secrets(tmp_path):
    """A ~/.ssh-like directory of the user's files, and what it holds."""
    d = tmp_path / "ssh"
    d.mkdir()
    (d / "id_rsa").write_text("PRIVATE KEY")
    (d / "config").write_text("Host *")
    return d, {"id_rsa": "PRIVATE KEY", "config": "Host *"}


def contents(d) -> dict[str, str]:
    return {p.name: p.read_bytes().decode(errors="replace") for p in sorted(d.iterdir())}


def one_line_error(proc: subprocess.CompletedProcess, needle: str) -> None:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in proc.stderr, proc.stderr
    assert "best grasp" not in proc.stdout  # refused before the search, not after it


def no_temporaries(d) -> None:
    left = [p.name for p in d.iterdir() if p.name.startswith(".graspkit")]
    assert not left, left


# ---------------------------------------------------------------- report directories


def test_report_into_a_link_to_the_users_directory_is_refused_and_nothing_moves(tmp_path, mesh, secrets):
    d, held = secrets
    link = tmp_path / "link"
    link.symlink_to(d)
    proc = cli("run", mesh, *FAST, "--report", str(link))
    one_line_error(proc, "holds files graspkit did not write")
    assert link.is_symlink() and os.readlink(link) == str(d)
    assert contents(d) == held
    no_temporaries(tmp_path)


def test_report_check_refuses_a_non_empty_directory_a_file_and_a_dangling_link(tmp_path, secrets):
    d, held = secrets
    with pytest.raises(GraspkitError, match=r"config, id_rsa"):
        check_out_dir(str(d))
    (tmp_path / "f").write_text("x")
    with pytest.raises(GraspkitError, match="not a directory"):
        check_out_dir(str(tmp_path / "f"))
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    with pytest.raises(GraspkitError, match="does not exist"):
        check_out_dir(str(tmp_path / "dangling"))
    assert not (tmp_path / "nowhere").exists() and contents(d) == held
    index = d / "index.html"
    index.write_text("<html>the user's page</html>")  # a report's name, not graspkit's page
    (d / "id_rsa").unlink()
    (d / "config").unlink()
    with pytest.raises(GraspkitError, match="index.html"):
        check_out_dir(str(d))


def _fake_report(tmp: str, text: str) -> list[str]:
    os.makedirs(tmp, exist_ok=True)
    for name in ("grasp_1.png", "index.html"):
        with open(os.path.join(tmp, name), "w") as fh:
            fh.write(f"<title>graspkit report: {text}</title>" if name == "index.html" else text)
    return ["grasp_1.png", "index.html"]


def test_publish_through_a_link_fills_its_directory_and_keeps_the_link(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    inode = real.stat().st_ino
    link = tmp_path / "latest"
    link.symlink_to(real)
    tmp = str(tmp_path / ".graspkit-report-1-a")
    publish(tmp, str(link), _fake_report(tmp, "first"))
    assert link.is_symlink() and real.stat().st_ino == inode  # the user's empty directory is kept
    assert (real / "grasp_1.png").read_text() == "first"
    tmp2 = str(tmp_path / ".graspkit-report-1-b")
    publish(tmp2, str(link), _fake_report(tmp2, "second"))
    assert link.is_symlink() and (link / "grasp_1.png").read_text() == "second"
    assert (tmp_path / ".graspkit-report-1-b" / "grasp_1.png").read_text() == "first"  # the old one, to remove


def test_stale_report_directories_lose_only_graspkit_files(tmp_path):
    dead = subprocess.Popen(["true"])
    dead.wait()
    stale = tmp_path / f".graspkit-report-{dead.pid}-abc"
    _fake_report(str(stale), "old")
    (stale / "notes.txt").write_text("somebody's")
    remove_stale(str(tmp_path))
    assert sorted(p.name for p in stale.iterdir()) == ["notes.txt"]
    (stale / "notes.txt").unlink()
    _fake_report(str(stale), "old")
    remove_stale(str(tmp_path))
    assert not stale.exists()


# ---------------------------------------------------------------- result files


def test_json_through_links_and_over_foreign_files(tmp_path, mesh):
    victim = tmp_path / "authorized_keys"
    victim.write_text("ssh-ed25519 AAAA")
    link = tmp_path / "out.json"
    link.symlink_to(victim)
    one_line_error(cli("run", mesh, *FAST, "--json", str(link)), "was not written by graspkit")
    assert link.is_symlink() and victim.read_text() == "ssh-ed25519 AAAA"
    one_line_error(cli("run", mesh, *FAST, "--json", str(victim)), "was not written by graspkit")
    assert victim.read_text() == "ssh-ed25519 AAAA"
    dangling = tmp_path / "dangling.json"
    dangling.symlink_to(tmp_path / "elsewhere.json")
    one_line_error(cli("run", mesh, *FAST, "--json", str(dangling)), "does not exist")
    assert not (tmp_path / "elsewhere.json").exists()
    # a link to graspkit's own result: the result it points at is replaced, the link stays
    target = tmp_path / "r.json"
    target.write_text(json.dumps({"schema": "graspkit.result/1"}))
    good = tmp_path / "good.json"
    good.symlink_to(target)
    proc = cli("run", mesh, *FAST, "--json", str(good), "-q")
    assert proc.returncode == 0, proc.stderr
    assert good.is_symlink() and json.loads(target.read_text())["grasp"]["faces"]
    no_temporaries(tmp_path)


@pytest.mark.parametrize(
    ("name", "needle"),
    [
        ("x" * 300 + ".json", "file name too long"),
        ("sub/", "ends with '/'"),
        ("new.json/", "ends with '/'"),
        ("adir", "is a directory"),
        ("missing/r.json", "output directory does not exist"),
    ],
)
def test_json_errors_are_refused_before_the_search(tmp_path, mesh, name, needle):
    (tmp_path / "adir").mkdir()
    (tmp_path / "sub").mkdir()
    start = time.monotonic()
    proc = cli("run", mesh, "--levels", "1", "--top-faces", "60", "--restarts", "400", "--json", f"{tmp_path}/{name}")
    one_line_error(proc, needle)
    assert "run 1" not in proc.stderr, proc.stderr  # no run started
    assert time.monotonic() - start < 120
    no_temporaries(tmp_path)


@pytest.mark.skipif(ROOT, reason="running as root: permissions do not stop root from writing")
def test_json_and_report_in_a_read_only_directory(tmp_path, mesh):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        one_line_error(cli("run", mesh, *FAST, "--json", str(ro / "r.json")), "not writable")
        one_line_error(cli("run", mesh, *FAST, "--report", str(ro / "rep")), "not writable")
    finally:
        ro.chmod(0o755)


def test_a_closed_stdout_is_a_one_line_error(mesh):
    proc = subprocess.run([sys.executable, "-m", "graspkit", "run", mesh, *FAST, "--json", "-"],
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, timeout=300,
                          preexec_fn=lambda: os.close(1))  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip() == "graspkit: error: --json: standard output is closed; give a file name instead of '-'"


def test_atomic_write_interrupted_keeps_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "r.json"
    target.write_text("old")

    def write(fh):
        fh.write("half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        files.atomic_write(target, write)
    assert target.read_text() == "old"
    no_temporaries(tmp_path)
    os.mkfifo(tmp_path / "fifo")
    with pytest.raises(GraspkitError, match="not a regular file"):
        files.atomic_write(tmp_path / "fifo", lambda fh: fh.write("x"))
    (tmp_path / "link").symlink_to(target)  # e.g. summary.csv linked to the user's file
    with pytest.raises(GraspkitError, match="is a symbolic link"):
        files.atomic_write(tmp_path / "link", lambda fh: fh.write("x"))
    assert target.read_text() == "old" and (tmp_path / "link").is_symlink()
    no_temporaries(tmp_path)


def test_the_api_writes_results_by_the_same_rules(tmp_path, mesh):
    from graspkit.result import Result

    proc = cli("run", mesh, *FAST, "--json", str(tmp_path / "r.json"), "-q")
    assert proc.returncode == 0, proc.stderr
    res = Result.from_json(tmp_path / "r.json")
    notes = tmp_path / "notes.txt"
    notes.write_text("mine")
    with pytest.raises(GraspkitError, match="was not written by graspkit"):
        res.to_json(notes)
    with pytest.raises(GraspkitError, match="is the input"):
        res.to_json(mesh)
    res.to_json(tmp_path / "r.json")  # its own result: replaced
    assert notes.read_text() == "mine" and Result.from_json(tmp_path / "r.json").doc == res.doc


@pytest.mark.skipif(not HAS_VTK, reason="VTK is not installed: pip install 'graspkit[osmesa]'")
def test_ctrl_c_while_a_report_is_written_leaves_the_old_report_and_no_temporaries(tmp_path, mesh):
    rep = tmp_path / "rep"
    rep.mkdir()
    tmp = str(tmp_path / ".graspkit-report-1-x")
    publish(tmp, str(rep), _fake_report(tmp, "old"))
    files.remove_owned(tmp, lambda p: True)
    before = contents(rep)
    proc = subprocess.Popen([sys.executable, "-m", "graspkit", "run", mesh, *FAST, "--report", str(rep),
                             "--renderer", "osmesa", "--width", "160", "--height", "120", "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            if any(p.name.startswith(".graspkit-report-") for p in tmp_path.iterdir()):
                break
            time.sleep(0.02)
        assert proc.poll() is None, "the run ended before its report was started"
        time.sleep(0.3)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    no_temporaries(tmp_path)
    if proc.returncode == 130:
        assert "interrupted" in err and "Traceback" not in err, err
        assert contents(rep) == before
    else:  # the report was finished before the signal arrived: then it is the new one, whole
        assert proc.returncode == 0, err
        assert "grasp_1.png" in contents(rep) and "landscape_1.png" in contents(rep)


# ---------------------------------------------------------------- resource faults named


@pytest.fixture(scope="module")
def long_mesh(tmp_path_factory):
    """A mesh on which 200 restarts over 2 workers take long enough to interrupt."""
    path = tmp_path_factory.mktemp("long") / "bean3.off"
    write_off(str(path), *bean(3))
    subprocess.run(
        [
            sys.executable,
            "-m",
            "graspkit",
            "run",
            str(path),
            "--levels",
            "2",
            "--restarts",
            "1",
            "-q",
            "--no-collision",
        ],
        check=True,
        timeout=300,
        capture_output=True,
    )  # fmt: skip (warm the cache)
    return str(path)


def _start_long(mesh: str) -> subprocess.Popen:
    """A long 2-worker run in its own process group (as a shell job), progress on stderr."""
    return subprocess.Popen([sys.executable, "-m", "graspkit", "run", mesh, "--levels", "2", "--restarts", "200",
                             "--workers", "2", "--no-collision"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)  # fmt: skip


def _children(pid: int) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as fh:
            return [int(p) for p in fh.read().split()]
    except OSError:
        return []


def _wait_for_workers(proc: subprocess.Popen, n: int = 2, timeout: float = 120) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        kids = _children(proc.pid)
        if len(kids) >= n:
            return kids
        time.sleep(0.05)
    raise AssertionError(f"no {n} workers appeared (exit {proc.poll()})")


@pytest.mark.skipif(not os.path.exists("/proc/self/task"), reason="needs Linux /proc to find the workers")
def test_ctrl_c_to_the_process_group_cancels_the_workers_without_tracebacks(long_mesh):
    proc = _start_long(long_mesh)
    try:
        kids = _wait_for_workers(proc)
        time.sleep(1.0)  # the workers are inside runs
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the parent and its workers
        t0 = time.monotonic()
        _, err = proc.communicate(timeout=60)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert err.strip().splitlines()[-1] == "graspkit: interrupted"
    assert took < 30, took
    time.sleep(0.5)
    assert not [k for k in kids if os.path.exists(f"/proc/{k}") and open(f"/proc/{k}/stat").read().split()[2] != "Z"]


@pytest.mark.skipif(not os.path.exists("/proc/self/task"), reason="needs Linux /proc to find the workers")
def test_a_killed_worker_is_named_with_its_signal(long_mesh):
    proc = _start_long(long_mesh)
    try:
        kids = _wait_for_workers(proc)
        time.sleep(1.0)
        os.kill(kids[0], signal.SIGKILL)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 2, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("graspkit: error: search: a worker process died (signal 9 (SIGKILL))"), err
    assert "search failed in a strategy" not in err and "Traceback" not in err


def test_too_many_open_files_is_named(mesh):
    import resource

    named = 0
    for limit in (10, 12, 14, 16):
        proc = subprocess.run([sys.executable, "-m", "graspkit", "run", mesh, *FAST[:4], "--workers", "2",
                               "--restarts", "4", "--no-collision", "-q"], capture_output=True, text=True, timeout=300,
                              preexec_fn=lambda n=limit: resource.setrlimit(resource.RLIMIT_NOFILE, (n, n)))  # fmt: skip
        assert "Traceback" not in proc.stderr and proc.returncode in (0, 2), proc.stderr
        if proc.returncode == 2:
            assert proc.stderr.strip() == (
                "graspkit: error: search: too many open files starting the worker processes "
                "(raise `ulimit -n` or use fewer --workers)"
            ), proc.stderr
            named += 1
    assert named, "no limit made the worker start-up run out of file descriptors"


def test_an_address_space_cap_is_one_line_naming_the_mesh(tmp_path):
    """`ulimit -v` 800 MB on an uncached run of a 82k-face mesh: one line, no traceback."""
    import resource

    path = tmp_path / "bean6.off"
    write_off(str(path), *bean(6))
    cap = 800 << 20
    proc = subprocess.run([sys.executable, "-m", "graspkit", "run", str(path), "--no-cache", "--no-collision",
                           "--workers", "1", "--restarts", "1", "-q"], capture_output=True, text=True, timeout=300,
                          preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_AS, (cap, cap)))  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f"graspkit: error: {path}: out of memory building the hierarchy (81920 faces; address space limited to "
        "800 MiB (ulimit -v); raise it or use a smaller mesh)"
    ], proc.stderr


def test_experiment_out_is_checked_before_any_run(tmp_path, mesh):
    (tmp_path / "file").write_text("the user's")
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    for out, needle in (("file", "exists and is not a directory"), ("dangling", "does not exist"),
                        ("file/sub/deeper", "is not a directory")):  # fmt: skip
        proc = cli("experiment", "levels", mesh, "--runs", "1", "--out", str(tmp_path / out), "-q")
        one_line_error(proc, needle)
    assert (tmp_path / "file").read_text() == "the user's" and not (tmp_path / "nowhere").exists()
    no_temporaries(tmp_path)


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs Linux /proc, a directory nobody can create files in")
def test_an_unwritable_parent_is_refused_before_the_search_even_as_root(mesh):
    for option, target in (("--json", "/proc/graspkit.json"), ("--report", "/proc/graspkit-report")):
        one_line_error(cli("run", mesh, *FAST, option, target), "cannot write in /proc")


def test_ctrl_c_early_in_an_uncached_run_says_interrupted(long_mesh):
    """SIGINT while the mesh loads, Open3D is imported and the hierarchy is built: one line."""
    said = 0
    for delay in (1.0, 2.0, 3.5):
        proc = subprocess.Popen([sys.executable, "-m", "graspkit", "run", long_mesh, "--no-cache", "-q",
                                 "--restarts", "50"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        assert "Traceback" not in err and "ImportError" not in err, err
        assert proc.returncode in (0, 130), (proc.returncode, err)
        # an interrupt while typer still parses the options ends with its silent 130 (cli/app.py's
        # main does not say "interrupted" then); once the command runs, it says so in one line
        if proc.returncode == 130 and err.strip():
            assert err.strip().splitlines() == ["graspkit: interrupted"], err
        said += proc.returncode == 130
    assert said, "every run finished before its signal"
