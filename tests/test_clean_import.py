"""Importing graspkit and using it leaves every other package exactly as that package made it.

Two fresh interpreters: one imports graspkit, runs `graspkit.synthesize` on the shipped bean,
imports the command line and shows its help; the other imports the same third-party modules
directly, without graspkit. Their import machinery (sys.meta_path, sys.path_hooks), their stand-in
modules and the identity of every public attribute of numba, SciPy, typer, click, Open3D (and
the standard modules graspkit could reach for) must agree. Nothing is timed here.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

#: the packages (and standard modules) whose state is compared
WATCHED = ("numba", "llvmlite", "numpy", "scipy", "typer", "click", "open3d", "fcl",
           "os", "sys", "threading", "atexit", "importlib", "warnings", "signal", "types")  # fmt: skip

#: the fingerprint of the interpreter, as Python code run in each fresh interpreter
FINGERPRINT = r'''
import importlib, inspect, sys, types

WATCHED = %(watched)r


def watched(name):
    return name.split(".")[0] in WATCHED


def ident(obj, deep=True):
    """What identifies `obj` across interpreters: where its code comes from, not its address;
    for a class (when `deep`), also its own methods'."""
    if isinstance(obj, types.ModuleType):
        return "module " + obj.__name__ + (" (in sys.modules)" if sys.modules.get(obj.__name__) is obj else "")
    func = getattr(obj, "__func__", obj)
    code = getattr(func, "__code__", None)
    name = f"{getattr(func, '__module__', None)}.{getattr(func, '__qualname__', type(func).__qualname__)}"
    if isinstance(code, types.CodeType):
        return f"function {name} {code.co_filename}:{code.co_firstlineno}"
    if isinstance(obj, type):
        if not deep:
            return f"class {obj.__module__}.{obj.__qualname__}"
        own = {k: ident(v, False) for k, v in sorted(vars(obj).items())
               if callable(v) or isinstance(v, (staticmethod, classmethod, property))}
        return f"class {obj.__module__}.{obj.__qualname__} {own}"
    if callable(obj):
        return f"callable {name} {type(obj).__module__}.{type(obj).__qualname__}"
    return f"value of type {type(obj).__module__}.{type(obj).__qualname__}"


def stand_in(name, module):
    """A module that is not what the import system made of its own file: no spec, or another's."""
    spec = getattr(module, "__spec__", None)
    return spec is None or spec.name != name or type(module) is not types.ModuleType


def fingerprint():
    modules = {}
    for name, module in sorted(sys.modules.items()):
        if not watched(name) or not isinstance(module, types.ModuleType):
            continue
        names = sorted(n for n in vars(module) if not n.startswith("_"))
        modules[name] = {n: ident(vars(module)[n]) for n in names}
    return {
        "meta_path": [ident(type(f)) for f in sys.meta_path],
        "path_hooks": [ident(h) for h in sys.path_hooks],
        "stand_ins": sorted(n for n, m in sys.modules.items() if watched(n) and stand_in(n, m)),
        "graspkit_modules_not_plain": sorted(n for n, m in sys.modules.items() if n.split(".")[0] == "graspkit"
                                            and type(m) is not types.ModuleType),
        "modules": modules,
    }
'''

#: the interpreter that uses graspkit: a run on the bean, the command line's help, a batch import
WITH_GRASPKIT = r"""
import io, contextlib
import graspkit
result = graspkit.synthesize(%(bean)r, seed=0, restarts=1, workers=1, cache=False)  # builds: Open3D is used
assert result.grasp is not None
import graspkit.batching
import graspkit.cli
from graspkit.cli import main
sys.argv = ["graspkit", "run", "--help"]
with contextlib.redirect_stdout(io.StringIO()):
    try:
        main()
    except SystemExit:
        pass
from numba.core.caching import FunctionCache
from numba.core.registry import CPUDispatcher
kernels = [(name, value) for mod_name, mod in list(sys.modules.items()) if mod_name.startswith("graspkit")
           for name, value in list(vars(mod).items()) if isinstance(value, CPUDispatcher)]
assert kernels, "no numba kernel found among graspkit's modules"
# numba's cache objects of graspkit's kernels load as numba's class says (no per-instance loader)
patched = sorted(name for name, k in kernels if type(k._cache) is FunctionCache and "load_overload" in vars(k._cache))
state = fingerprint()
state["patched_caches"] = patched
print("FINGERPRINT " + json.dumps(state))
"""

#: the interpreter without graspkit: the same watched modules, imported directly, and a typer
#: program's help shown (typer installs its exception hook when a program runs)
WITHOUT_GRASPKIT = r"""
for name in %(names)r:
    try:
        importlib.import_module(name)
    except Exception:
        pass
import contextlib, io, typer
program = typer.Typer()
program.command("a")(lambda: None)
program.command("b")(lambda: None)
with contextlib.redirect_stdout(io.StringIO()):
    try:
        program(["a", "--help"], standalone_mode=False)
    except SystemExit:
        pass
state = fingerprint()
state["patched_caches"] = []
print("FINGERPRINT " + json.dumps(state))
"""


def interpreter(body: str) -> dict:
    """Run FINGERPRINT + `body` in a fresh interpreter (outside the checkout); its fingerprint."""
    code = "import json\n" + FINGERPRINT % {"watched": WATCHED} + body
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900, env=env,
                         cwd=os.path.dirname(str(REPO)))  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    line = [x for x in res.stdout.splitlines() if x.startswith("FINGERPRINT ")][-1]
    return json.loads(line[len("FINGERPRINT ") :])


def test_importing_and_running_graspkit_changes_no_other_package():
    used = interpreter(WITH_GRASPKIT % {"bean": str(REPO / "meshes" / "bean.off")})
    alone = interpreter(WITHOUT_GRASPKIT % {"names": sorted(used["modules"])})
    problems = []
    for what in ("meta_path", "path_hooks"):
        if used[what] != alone[what]:
            problems.append(f"sys.{what} differs: {used[what]} with graspkit, {alone[what]} without")
    if used["stand_ins"] != alone["stand_ins"]:
        problems.append(f"stand-in modules in sys.modules: {sorted(set(used['stand_ins']) ^ set(alone['stand_ins']))}")
    if used["graspkit_modules_not_plain"]:
        problems.append(f"graspkit modules whose class was swapped: {used['graspkit_modules_not_plain']}")
    if used["patched_caches"]:
        problems.append(f"numba cache loaders replaced on graspkit's kernels: {used['patched_caches']}")
    both = sorted(set(used["modules"]) & set(alone["modules"]))
    assert len(both) > 100 and {"numba", "scipy.spatial", "typer", "open3d"} <= set(both)
    for name in both:
        mine, theirs = used["modules"][name], alone["modules"][name]
        diff = sorted(n for n in set(mine) | set(theirs) if mine.get(n) != theirs.get(n))
        for n in diff[:5]:
            problems.append(f"{name}.{n}: {mine.get(n)} with graspkit, {theirs.get(n)} without")
    assert not problems, "graspkit changed other packages:\n" + "\n".join(p[:400] for p in problems)
