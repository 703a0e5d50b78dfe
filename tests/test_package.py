"""The package as users meet it: packaged data, extras, exception classes and static types."""

from __future__ import annotations

import ast
import errno
import importlib
import importlib.resources
import os
import pickle
import shutil
import subprocess
import sys
import textwrap
import tomllib
import zipfile
from pathlib import Path

import pytest

import graspkit
from graspkit import extras
from graspkit.errors import GraspkitError, MeshNotFound, MissingExtra

REPO = Path(__file__).resolve().parent.parent
PACKAGE = REPO / "graspkit"
OPTIONAL = {name.split(".")[0] for names in extras.EXTRAS.values() for name in names}


def _env() -> dict[str, str]:
    """The environment for a child interpreter that imports this checkout's graspkit."""
    return {**os.environ, "PYTHONPATH": str(REPO)}


# --------------------------------------------------------------------------- package data


def test_packaged_bean_is_the_generated_bean_and_the_clones_copy(tmp_path):
    from graspkit.shapes import bean, write_off

    packaged = importlib.resources.files("graspkit").joinpath("data", "bean.off").read_bytes()
    write_off(str(tmp_path / "bean.off"), *bean(4))  # what meshes/make_meshes.py writes
    assert packaged == (tmp_path / "bean.off").read_bytes()
    assert packaged == (REPO / "meshes" / "bean.off").read_bytes()


def test_default_mesh_is_the_package_data_file():
    path = Path(graspkit.default_mesh())
    assert path == Path(graspkit.__file__).parent / "data" / "bean.off"
    assert path.read_bytes()[:4] == b"OFF\n"


def test_pyproject_ships_the_data_and_keeps_optional_parts_out_of_the_core():
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())
    data = meta["tool"]["setuptools"]["package-data"]["graspkit"]
    assert "py.typed" in data and "data/*.off" in data
    core = {_requirement_name(r) for r in meta["project"]["dependencies"]}
    declared = meta["project"]["optional-dependencies"]
    for extra in extras.EXTRAS:
        assert extra in declared, extra
        assert not {_requirement_name(r) for r in declared[extra]} & core, extra
    assert not core & {"dask", "distributed", "pyarrow", "pandas", "vtk"}
    assert set(extras.EXTRAS) <= set(_expand(declared, "all"))
    assert {"batch", "parquet"} <= set(_expand(declared, "test"))


def _requirement_name(req: str) -> str:
    for stop in "<>=[; ":
        req = req.split(stop)[0]
    return req.lower()


def _expand(declared: dict[str, list[str]], extra: str) -> list[str]:
    """The extras that `extra` pulls in through ``graspkit[...]`` requirements."""
    out = []
    for req in declared[extra]:
        if req.startswith("graspkit["):
            out += req.split("[")[1].split("]")[0].split(",")
    return out


def test_default_mesh_works_from_a_zipped_package(tmp_path):
    archive = tmp_path / "graspkit.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        for f in PACKAGE.rglob("*"):
            if f.is_file() and "__pycache__" not in f.parts:
                zf.write(f, f.relative_to(REPO).as_posix())
    code = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(archive)!r})
        import graspkit, graspkit.api
        assert graspkit.__file__.startswith({str(archive)!r}), graspkit.__file__
        from graspkit.readers import read_bytes
        path = graspkit.api.default_mesh()
        assert not path.startswith({str(archive)!r}), path
        print(path)
        print(len(read_bytes(path)))
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                          env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    path, size = proc.stdout.split()
    assert int(size) == (REPO / "meshes" / "bean.off").stat().st_size
    assert not os.path.exists(path), "the extracted copy outlived the interpreter"


# --------------------------------------------------------------------------- exceptions


def test_a_bad_option_is_a_value_error():
    with pytest.raises(ValueError, match="mu") as info:
        graspkit.Settings(mu=-1.0).check()
    assert isinstance(info.value, GraspkitError)


def test_a_missing_mesh_is_a_file_not_found_error(tmp_path):
    missing = str(tmp_path / "missing.off")
    with pytest.raises(FileNotFoundError) as info:
        graspkit.load(missing)
    exc = info.value
    assert isinstance(exc, MeshNotFound) and isinstance(exc, ValueError)
    assert str(exc) == f"{missing}: no such file"
    assert (exc.errno, exc.filename, exc.source, exc.problem) == (errno.ENOENT, missing, missing, "no such file")


@pytest.mark.parametrize(
    "exc",
    [
        GraspkitError("--mu", "must be >= 0"),
        MeshNotFound("a.off"),
        MissingExtra("graspkit batch", "needs the batch extra: pip install 'graspkit[batch]'"),
    ],  # fmt: skip
)
def test_errors_pickle_whole(exc):
    back = pickle.loads(pickle.dumps(exc))
    assert type(back) is type(exc)
    assert (back.source, back.problem, str(back)) == (exc.source, exc.problem, str(exc))
    if isinstance(exc, OSError):
        assert (back.errno, back.filename) == (errno.ENOENT, "a.off")


# --------------------------------------------------------------------------- extras


def test_require_names_the_pip_install_of_a_missing_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # this test's own interpreter: "not installed"
    with pytest.raises(ImportError) as info:
        extras.require("distributed", "batch", "graspkit batch")
    assert isinstance(info.value, MissingExtra)
    assert str(info.value) == "graspkit batch: needs the batch extra: pip install 'graspkit[batch]'"


def test_require_lets_a_broken_installed_package_speak_for_itself(tmp_path, monkeypatch):
    pkg = tmp_path / "graspkit_test_broken_dep"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("import graspkit_test_no_such_module\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ModuleNotFoundError) as info:
        extras.require("graspkit_test_broken_dep", "batch", "graspkit batch")
    assert not isinstance(info.value, MissingExtra)
    assert info.value.name == "graspkit_test_no_such_module"


def test_every_optional_import_goes_through_require():
    """Each function importing dask, distributed, pyarrow, pandas or VTK calls extras.require first."""
    offenders = []
    for path in PACKAGE.rglob("*.py"):
        if path.name == "extras.py":
            continue
        tree = ast.parse(path.read_text(), str(path))
        scopes: list[ast.AST] = [
            tree,
            *(n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)),
        ]
        for scope in scopes:
            body = list(ast.iter_child_nodes(scope)) if scope is tree else list(ast.walk(scope))
            first_require = min((n.lineno for n in body if _is_require(n)), default=None)
            for node in body:
                for module in _imported(node):
                    if module in OPTIONAL and (scope is tree or first_require is None or node.lineno < first_require):
                        offenders.append(f"{path.relative_to(REPO)}:{node.lineno} imports {module}")
    assert not offenders, offenders


def _imported(node: ast.AST) -> list[str]:
    if isinstance(node, ast.Import):
        return [a.name.split(".")[0] for a in node.names]
    if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
        return [node.module.split(".")[0]]
    return []


def _is_require(node: ast.AST) -> bool:
    return (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "require"
            and isinstance(node.func.value, ast.Name) and node.func.value.id == "extras")  # fmt: skip


def test_batch_without_dask_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    code = textwrap.dedent(f"""
        import sys
        sys.modules["dask"] = None  # as if the batch extra were not installed
        sys.modules["distributed"] = None
        sys.argv = ["graspkit", "batch", {str(REPO / "meshes" / "bean.off")!r}, "--out", {str(out)!r}]
        from graspkit._entry import main
        main()
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_env(), cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr == "graspkit: error: graspkit batch: needs the batch extra: pip install 'graspkit[batch]'\n"
    assert not out.exists()


# --------------------------------------------------------------------------- public names and types


def test_all_names_every_export_and_each_is_its_modules_object():
    assert set(graspkit.__all__) == {"__version__", *graspkit._EXPORTS}
    for name, module in graspkit._EXPORTS.items():
        assert getattr(graspkit, name) is getattr(importlib.import_module(module), name), name
    assert graspkit.Run.__module__ == "graspkit.multilevel"


def test_type_checking_imports_name_the_same_objects_as_the_lazy_exports():
    tree = ast.parse((PACKAGE / "__init__.py").read_text())
    block = next(n for n in tree.body if isinstance(n, ast.If) and getattr(n.test, "id", "") == "TYPE_CHECKING")
    typed = {a.asname or a.name: n.module for n in block.body if isinstance(n, ast.ImportFrom) for a in n.names}
    assert typed == graspkit._EXPORTS


def test_progress_receives_public_run_records():
    seen: list[object] = []
    result = graspkit.synthesize(levels=2, top_faces=8, restarts=2,
                                 progress=lambda done, total, run: seen.append((done, total, run)))  # fmt: skip
    assert [(d, t) for d, t, _ in seen] == [(1, 2), (2, 2)]
    assert all(isinstance(run, graspkit.Run) for *_, run in seen)
    assert sorted(run.seed for *_, run in seen) == sorted(r.seed for r in result.runs)


@pytest.mark.slow
def test_typed_example_passes_mypy_strict_and_synthesize_is_not_any(tmp_path):
    pytest.importorskip("mypy")
    reveal = tmp_path / "reveal.py"
    reveal.write_text("import graspkit\nreveal_type(graspkit.synthesize)\nreveal_type(graspkit.Run)\n")
    config = tmp_path / "mypy.ini"  # graspkit's own modules are checked as an installed package's: not reported
    config.write_text(f"[mypy]\nstrict = True\nmypy_path = {REPO}\n\n[mypy-graspkit.*]\nignore_errors = True\n")
    proc = subprocess.run(
        [sys.executable, "-m", "mypy", "--config-file", str(config), "--cache-dir", str(tmp_path / "cache"),
         str(REPO / "examples" / "typed_example.py"), str(reveal)],
        capture_output=True, text=True, cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    notes = [ln for ln in proc.stdout.splitlines() if "Revealed type" in ln]
    assert len(notes) == 2, proc.stdout
    assert "-> graspkit.result.Result" in notes[0] and "progress:" in notes[0]
    assert "graspkit.multilevel.Run" in notes[1]
    assert all('"Any"' not in ln for ln in notes)


def test_check_wheel_script_is_executable_shell():
    script = REPO / "scripts" / "check_wheel.sh"
    assert os.access(script, os.X_OK)
    assert shutil.which("bash") is None or subprocess.run(["bash", "-n", str(script)]).returncode == 0
