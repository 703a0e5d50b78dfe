"""What a command imports (issue 16, target 1): lazily only what it uses. Nothing is timed here."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from graspkit.shapes import bean, icosphere, write_off


def modules_after(code: str, *args: str) -> dict:
    """Run `code` in a fresh interpreter, then report which of some heavy modules it imported."""
    probe = (
        f"import sys, json\n{code}\n"
        "print(json.dumps({m: m in sys.modules for m in ('open3d', 'dash', 'plotly', 'scipy.optimize', "
        "'numba', 'numpy', 'fcl')}))"
    )
    res = subprocess.run([sys.executable, "-c", probe, *args], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("command", [["--help"], ["plugins"]])
def test_help_and_plugins_import_no_numerics_beyond_numpy(command):
    code = (
        "sys.argv = ['graspkit', *sys.argv[1:]]\n"
        "from graspkit.cli import main\n"
        "try:\n    main()\nexcept SystemExit:\n    pass\n"
    )
    seen = modules_after(code, *command)
    assert not seen["open3d"] and not seen["numba"] and not seen["scipy.optimize"] and not seen["fcl"]
    if command == ["--help"]:
        assert not seen["numpy"]


def test_a_cached_run_imports_neither_open3d_nor_the_optimizer(tmp_path):
    mesh, cache = tmp_path / "bean.off", tmp_path / "cache"
    write_off(str(mesh), *bean(3))  # a mesh with a reachable grasp: exit code 0
    code = (
        "import os\n"
        f"os.environ['GRASPKIT_CACHE'] = {str(cache)!r}\n"
        "sys.argv = ['graspkit', 'run', *sys.argv[1:]]\n"
        "from graspkit.cli import main\n"
        "try:\n    main()\nexcept SystemExit as exc:\n    assert not exc.code, exc.code\n"
    )
    first = modules_after(code, str(mesh), "-q", "--workers", "1")
    assert first["open3d"]  # decimated and fingertip-checked
    again = modules_after(code, str(mesh), "-q", "--workers", "1")
    assert not again["open3d"] and not again["scipy.optimize"] and again["fcl"]  # fcl: the clearances
    assert again["numba"]  # the kernels, loaded from numba's cache


def test_option_values_are_converted_and_refused_as_before(tmp_path):
    def cli(*args):
        return subprocess.run([sys.executable, "-m", "graspkit", *args], capture_output=True, text=True, timeout=300)

    for args, words in ((["--contacts", "x"], "Input should be a valid integer"),
                        (["--reach", "-3"], "greater than or equal to 0")):  # fmt: skip
        bad = cli("run", *args)
        assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
        assert f"graspkit: error: Invalid value for '{args[0]}'" in bad.stderr and words in bad.stderr
    mesh, out = tmp_path / "sphere.off", tmp_path / "r.json"
    write_off(str(mesh), *icosphere(2))
    ok = cli("run", str(mesh), "-m", "3", "--reach", "0.6", "--seed", "4", "--no-cache", "-q", "--workers", "1",
             "--json", str(out))  # fmt: skip
    assert ok.returncode == 0, ok.stderr
    params = json.loads(out.read_text())["params"]
    assert (params["contacts"], params["reach"], params["seed"]) == (3, 0.6, 4)


@pytest.mark.parametrize("fast", [True, False])
@pytest.mark.parametrize(("code", "rc", "err"), [("None", 0, ""), ("3", 3, ""), ("'boom'", 1, "boom")])
def test_the_program_exits_with_mains_code_after_the_exit_handlers(code, rc, err, fast, tmp_path):
    flag = tmp_path / "handler-ran"
    probe = (
        "import atexit, sys, threading, time\n"
        "import graspkit.cli\n"
        "app = sys.modules['graspkit.cli.app']  # the module (graspkit.cli.app is also the Typer object)\n"
        "def fake():\n"
        f"    {'app.fast_exit()' if fast else 'pass'}\n"
        f"    atexit.register(lambda: open({str(flag)!r}, 'w').write('yes'))\n"
        "    threading.Thread(target=lambda: (time.sleep(0.2), print('thread done', flush=True))).start()\n"
        "    print('written', end='')\n"
        f"    raise SystemExit({code})\n"
        "app.main = fake\n"
        "app.run_program()\n"
        "print('not reached')\n"
    )
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert res.returncode == rc
    assert res.stdout.startswith("written") and "thread done" in res.stdout and "not reached" not in res.stdout
    assert res.stderr.strip() == err
    assert flag.read_text() == "yes"


def _fresh_numba(tmp_path, name: str) -> dict:
    """The environment with an empty numba cache of its own (and no logging configured)."""
    import os

    return {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / name)}


def test_a_process_that_compiles_says_so_once_before_and_one_that_loads_says_nothing(tmp_path):
    code = (
        "import numpy as np, sys\n"
        "from graspkit import bounds\n"
        "sys.stderr.write('before\\n'); sys.stderr.flush()\n"
        "support, index = np.arange(12.0).reshape(3, 4), np.array([[0, 2], [1, 1]])\n"
        "print(bounds.gathered_support_bound(support, index).tolist())\n"
        "print(bounds.gathered_support_bound(support, index[:1]).tolist())\n"
    )
    env = _fresh_numba(tmp_path, "numba")
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, env=env)
            for _ in range(2)]  # fmt: skip
    for res in runs:
        assert res.returncode == 0, res.stderr
        assert res.stdout.split() == ["[8.0,", "4.0]", "[8.0]"]  # min over d of max(rows 0, 2) = 8; of row 1 = 4
    first, second = (res.stderr.strip().splitlines() for res in runs)
    assert first[0] == "before" and len(first) == 2  # after the import, before the compile, once
    assert first[1].startswith("graspkit: compiling numba kernels once (about ") and "graspkit warm" in first[1]
    assert second == ["before"]  # loaded from numba's cache: nothing to say


@pytest.mark.slow
def test_warm_compiles_every_kernel_and_then_nothing_is_left_to_compile(tmp_path):
    env = _fresh_numba(tmp_path, "numba")
    warm = subprocess.run([sys.executable, "-m", "graspkit", "warm"], capture_output=True, text=True, timeout=1800,
                          env=env)  # fmt: skip
    assert warm.returncode == 0, warm.stderr
    lines = warm.stdout.strip().splitlines()
    import graspkit.bounds  # noqa: F401  (graspkit.bounds and graspkit.certification declare the kernels)
    import graspkit.certification  # noqa: F401
    from graspkit import kernels

    standalone = list(kernels.KERNELS.values())
    assert len(lines) == len(standalone) + 1 and all(" compiled in " in line for line in lines[:-1])
    assert lines[-1].startswith(f"graspkit: warm: {len(standalone)} kernels ready, {len(standalone)} compiled")
    again = subprocess.run([sys.executable, "-m", "graspkit", "warm"], capture_output=True, text=True, timeout=600,
                           env=env)  # fmt: skip
    assert again.returncode == 0 and "already in numba's cache" in again.stdout and " 0 compiled" in again.stdout
    mesh, out = tmp_path / "bean.off", tmp_path / "r.json"
    write_off(str(mesh), *bean(3))
    run = subprocess.run([sys.executable, "-m", "graspkit", "run", str(mesh), "--no-cache", "-q", "--workers", "1",
                          "--json", str(out)], capture_output=True, text=True, timeout=600, env=env)  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "compiling numba kernels" not in run.stderr


def test_a_kernel_declaring_an_unknown_local_type_is_a_one_line_error():
    """`kernel(..., locals=...)` names numba types as strings; a name that is no numba type fails when
    the kernel is made, naming the kernel, the variable and the name (not numba's own traceback)."""
    from graspkit import kernels

    @kernels.kernel("int64(int64)", locals={"count": "int65"})
    def counting(n: int) -> int:
        count = 0
        for _ in range(n):
            count += 1
        return count

    try:
        with pytest.raises(ValueError, match=r"kernel counting: locals: count: 'int65' is not a numba type"):
            counting(3)
    finally:
        kernels.KERNELS.pop(f"{__name__}.counting", None)
