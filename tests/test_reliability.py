"""Hostile input to `graspkit run`: options, output targets, bounded work, faulty plugins, orphans."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from conftest import cli_in_process
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from graspkit.errors import GraspkitError
from graspkit.plugin import contracts, registry
from graspkit.shapes import bean, write_off

GRASPKIT = [sys.executable, "-m", "graspkit"]

FAULTY = '''
"""Strategies that return what their interfaces forbid."""
import numpy as np


class Short:
    description = "one value too few"
    def __call__(self, points, normals, center):
        return np.zeros(len(points) - 1)


class NotANumber:
    description = "NaN"
    def __call__(self, points, normals, center):
        return np.full(len(points), np.nan)


class Text:
    description = "text"
    def __call__(self, points, normals, center):
        return np.array(["good"] * len(points))


class Negative:
    description = "negative R"
    def __call__(self, points):
        return -np.ones(len(points))


class Repeats:
    description = "a start with a face twice"
    def __call__(self, level, contacts, rng, objective):
        return np.zeros((1, contacts), dtype=np.int64)


class PastTheEnd:
    description = "a face past the last"
    def __call__(self, level, contacts, rng, objective):
        return np.arange(contacts)[None] + level.n_faces


class TakeOver:
    description = "claims graspkit's own name"
    def __call__(self, points, normals, center):
        return np.ones(len(points))
'''

ENTRY_POINTS = {
    "faulty": """
        [graspkit.quality]
        short = graspkit_faulty:Short
        nan = graspkit_faulty:NotANumber
        text = graspkit_faulty:Text
        l1 = graspkit_faulty:TakeOver
        dup = graspkit_faulty:TakeOver
        [graspkit.reachability]
        negative = graspkit_faulty:Negative
        [graspkit.initializer]
        repeats = graspkit_faulty:Repeats
        past = graspkit_faulty:PastTheEnd
    """,
    "other": """
        [graspkit.quality]
        dup = graspkit_faulty:TakeOver
    """,
}


@pytest.fixture(scope="module")
def plugins(tmp_path_factory):
    """Two fake distributions (graspkit-faulty 0.1, graspkit-other 0.2) on a PYTHONPATH folder."""
    root = tmp_path_factory.mktemp("plugins")
    (root / "graspkit_faulty.py").write_text(FAULTY)
    for name, version in (("faulty", "0.1"), ("other", "0.2")):
        info = root / f"graspkit_{name}-{version}.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: graspkit-{name}\nVersion: {version}\n")
        (info / "entry_points.txt").write_text(textwrap.dedent(ENTRY_POINTS[name]))
    return root


@pytest.fixture(scope="module")
def mesh_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("m") / "bean2.off"
    v, f = bean(2)
    write_off(str(path), v * 10.0, f)
    return path


def cli(*args: str, path=None, timeout: float = 180) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    if path is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(path), env.get("PYTHONPATH", "")])
    return subprocess.run([*GRASPKIT, *args], capture_output=True, text=True, env=env, timeout=timeout)


def one_line_error(p: subprocess.CompletedProcess, *words: str) -> None:
    assert p.returncode == 2, (p.returncode, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("graspkit: error:"), p.stderr
    assert "Traceback" not in p.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


FAST = ["--levels", "1", "--no-collision", "--beam", "1", "-q"]


@pytest.mark.parametrize(
    ("option", "fault"),
    [
        (["--quality", "short"], "returned shape"),
        (["--quality", "nan"], "returned nan"),
        (["--quality", "text"], "not numbers"),
        (["--reachability", "negative"], "must be >= 0"),
        (["--init", "repeats"], "repeats a face"),
        (["--init", "past"], "outside 0.."),
    ],
)
def test_a_faulty_plugin_is_named_with_its_package_and_fault(plugins, mesh_file, tmp_path, option, fault):
    out = tmp_path / "g.json"
    p = cli("run", str(mesh_file), *option, *FAST, "--json", str(out), path=plugins)
    one_line_error(p, option[1], "graspkit-faulty 0.1", fault, str(mesh_file))
    assert not out.exists()


def test_builtin_names_cannot_be_taken_over_and_clashes_name_both(plugins, mesh_file):
    p = cli("plugins", path=plugins)
    l1 = [line for line in p.stdout.splitlines() if line.strip().startswith("l1 ")]
    assert l1 and "graspkit 0." in l1[0]
    assert "graspkit-faulty 0.1" in p.stdout.split(l1[0])[1].splitlines()[1]  # listed as ignored
    p = cli("run", str(mesh_file), *FAST, "--json", "-", path=plugins)
    assert p.returncode == 0 and json.loads(p.stdout)["grasp"]["force_closed"]  # graspkit's l1 ran
    p = cli("run", str(mesh_file), "--quality", "dup", *FAST, path=plugins)
    one_line_error(p, "graspkit-faulty 0.1", "graspkit-other 0.2")


def test_contracts_accept_what_the_interfaces_allow():
    assert contracts.values("quality", [0.1, np.inf], 2, "bound", allow_inf=True).tolist() == [0.1, np.inf]
    with pytest.raises(GraspkitError, match="shape"):
        contracts.values("quality", [[0.1, 0.2]], 2, "Q")
    assert contracts.starts(np.array([[3.0, 1.0, 2.0]]), 3, 5, None).tolist() == [[3, 1, 2]]
    with pytest.raises(GraspkitError, match="non-integer"):
        contracts.starts(np.array([[0.5, 1, 2]]), 3, 5, None)
    with pytest.raises(GraspkitError, match="fingertip"):
        contracts.starts(np.array([[0, 1, 2]]), 3, 5, np.array([True, False, True, True, True]))
    with pytest.raises(GraspkitError, match="empty face set"):
        contracts.neighbourhoods([np.array([1]), np.array([], int)], np.array([1, 2]), 5)
    assert registry.entries("quality")["l1"].distribution == "graspkit"


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--contacts", "1"], ["--contacts"]),
        (["--bogus"], ["--bogus"]),
        (["--seed", "-1"], ["--seed"]),
        (["--alpha", "inf"], ["--alpha"]),
        (["--reach", "nan"], ["--reach"]),
        (["--mu", "abc"], ["--mu"]),
        (["--cone-edges", "100000"], ["--cone-edges"]),
        (["--opt", "mu=-1"], ["mu must be a finite number"]),
        (["--opt", "mu=nan"], ["mu must be a finite number"]),
        (["--opt", "edges=2"], ["--quality: ", "edges must be an integer in [3, 64]"]),
        (["--finger-length", "1e9"], ["--finger-length", "larger than the object"]),
        (["-m", "6"], ["6 contacts", "grasps per step"]),
        (["--time-budget", "inf"], ["--time-budget"]),
    ],
)
def test_option_errors_are_one_line_before_any_work(mesh_file, tmp_path, args, words):
    out = tmp_path / "g.json"
    p = cli("run", str(mesh_file), *args, "--json", str(out))
    one_line_error(p, *words)
    assert not out.exists()


def test_outputs_never_destroy(mesh_file, tmp_path):
    copy = tmp_path / "mesh.off"
    copy.write_bytes(mesh_file.read_bytes())
    before = copy.read_bytes()
    one_line_error(cli("run", str(copy), "--json", str(copy), *FAST), "is the input")
    assert copy.read_bytes() == before
    link = tmp_path / "link.json"
    link.symlink_to(copy)
    one_line_error(cli("run", str(copy), "--json", str(link), *FAST), "is the input")
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    one_line_error(cli("run", str(copy), "--json", str(fifo), *FAST), "not a regular file")
    assert fifo.is_fifo()
    one_line_error(cli("run", str(copy), "--json", str(tmp_path), *FAST), "not a regular file")
    same = tmp_path / "x"
    one_line_error(cli("run", str(copy), "--json", str(same), "--report", str(same), *FAST), "same path")
    assert not same.exists()
    one_line_error(cli("run", str(copy), "--json", "/proc/version", *FAST))
    for target in ("/proc/x", "", str(tmp_path / ("r" * 300))):
        one_line_error(cli("run", str(copy), "--report", target, *FAST))
    one_line_error(cli("run", str(copy), "--json", str(tmp_path / ("n" * 300)), *FAST), "too long")


@pytest.mark.slow
def test_workers_end_with_their_parent(shared_mesh, tmp_path):
    """Kill -9 the parent of a 2-worker run: its workers get SIGTERM from the kernel and go."""
    mesh = shared_mesh("stanford-bunny.obj")
    marker = tmp_path / "orphan-check.json"
    proc = subprocess.Popen([*GRASPKIT, "run", str(mesh), "--restarts", "60", "--workers", "2", "--no-collision",
                             "-q", "--json", str(marker)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip

    def workers() -> list[int]:
        out = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
        return [int(x) for x in out]

    for _ in range(600):  # wait (up to a minute) until the pool's processes exist
        if len(workers()) >= 2 or proc.poll() is not None:
            break
        time.sleep(0.1)
    children = workers()
    assert len(children) >= 2 and proc.poll() is None
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    alive = children
    for _ in range(300):
        alive = [c for c in alive if os.path.exists(f"/proc/{c}") and "Z" not in _state(c)]
        if not alive:
            break
        time.sleep(0.1)
    assert not alive, f"workers {alive} outlived their parent"
    assert not marker.exists()


def _state(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0]
    except OSError:
        return "Z"


def test_ctrl_c_while_starting_is_one_line(mesh_file):
    """SIGINT at several moments of start-up (imports, mesh loading): never a traceback."""
    for delay in (0.2, 0.6, 1.2):
        proc = subprocess.Popen([*GRASPKIT, "run", str(mesh_file), "--no-collision", "-q"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        assert "Traceback" not in err, err
        if proc.returncode != 0:  # 0 only if the run finished before the signal
            assert proc.returncode in (130, -signal.SIGINT), (proc.returncode, err)
            assert len(err.strip().splitlines()) <= 1


OPTIONS = ["--contacts", "--mu", "--cone-edges", "--reach", "--alpha", "--levels", "--top-faces", "--neighborhood",
           "--quality", "--init", "--seed", "--beam", "--objective", "--opt", "--finger-radius", "--finger-length"]  # fmt: skip


def _number_text() -> st.SearchStrategy[str]:
    return st.one_of(
        st.floats(allow_nan=True, allow_infinity=True).map(repr),
        st.integers(-(10**15), 10**15).map(str),
        st.sampled_from(["", " ", "1e309", "-0", "0x10", "nan", "inf", "3,5", "mu=1", "edges=2", "eta=9", "1.5e-300"]),
        st.text(max_size=8),
    )


@pytest.fixture(scope="module")
def tiny_mesh(tmp_path_factory):
    from graspkit.shapes import icosphere

    path = tmp_path_factory.mktemp("tiny") / "ico.off"
    write_off(str(path), *icosphere(1))
    return path


@settings(max_examples=200, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(option=st.sampled_from(OPTIONS), value=_number_text())
def test_fuzzed_option_values_give_a_result_or_one_line(tiny_mesh, option, value):
    """In process (no start-up per case): any value of any option ends in exit 0 or one error line."""
    import contextlib
    import io

    from graspkit import cli

    argv = ["graspkit", "run", str(tiny_mesh), "--levels", "0", "--no-collision", "-q", "--beam", "1", option, value]
    err = io.StringIO()
    old = sys.argv
    sys.argv = argv
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            with pytest.raises(SystemExit) as stop:
                cli.main()
    finally:
        sys.argv = old
    text = err.getvalue().strip()
    assert "Traceback" not in text, (argv, text)
    assert stop.value.code in (0, 2, 3), (argv, stop.value.code, text)  # 3: a result without a usable grasp
    if stop.value.code == 2:
        lines = [line for line in text.splitlines() if not line.startswith("graspkit: warning:")]
        assert len(lines) == 1 and lines[0].startswith("graspkit: error:"), (argv, text)


def test_huge_and_tiny_coordinates_give_the_same_mesh(tmp_path):
    """1e300 and 1e-300 times a mesh: areas neither overflow nor vanish; the normalised mesh is the
    plain one's (to rounding of the decimal file) and `run` finds a force-closed grasp on it."""
    from graspkit import mesh as meshmod

    v, f = bean(2)
    loaded = {}
    for name, factor in (("plain", 1.0), ("huge", 1e300), ("tiny", 1e-300)):
        path = tmp_path / f"{name}.off"
        write_off(str(path), v * factor, f)
        loaded[name] = meshmod.load(path)
        if name != "plain":
            p = cli_in_process("run", str(path), *FAST, "--json", "-")
            assert p.returncode == 0, p.stderr
            assert json.loads(p.stdout)["grasp"]["force_closed"]
    plain = loaded["plain"]
    for name, factor in (("huge", 1e300), ("tiny", 1e-300)):
        m = loaded[name]
        assert np.array_equal(m.faces, plain.faces) and m.closed == plain.closed
        assert np.allclose(m.vertices, plain.vertices, atol=1e-12)
        assert m.scale == pytest.approx(plain.scale * factor, rel=1e-12)
