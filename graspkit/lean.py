"""The few compiled parts of SciPy and numba graspkit uses, imported without what comes with them.

`from scipy.spatial import ConvexHull` runs scipy.spatial's package ``__init__``, which imports
scipy.special, scipy.linalg, scipy.sparse, the distance and rotation modules and SciPy's array-API
layer (about 0.25 s, more than the hulls of a cached run cost); numba's CPU target, set up before
the first kernel runs, imports scipy.linalg (0.1-0.2 s) only to see whether its BLAS module loads.
Here the extension modules themselves (``scipy.spatial._qhull``, ``scipy.spatial._ckdtree``,
``scipy.linalg.cython_blas``, ``cython_lapack``) are loaded under their own names, without their
packages' ``__init__``: they are the same modules (the same classes and functions) the packages
would import, and a later ``import scipy.spatial`` reuses them and gets them as attributes, as
usual. `ConvexHull`, `QhullError` and `cKDTree` are SciPy's classes; `njit` is numba's, whose
kernels, when cached on disk, load without numba's whole CPU target being set up (`quicken`).

This relies on SciPy's layout (which extension modules hold these names) and on numba's cache
internals: when a module is not where it is expected or does not load, the ordinary import is used
instead (`FALLBACKS` counts those), and a kernel that does not load the quick way is loaded or
compiled numba's own way (`QUICK_FALLBACKS`), so the cost of a change in SciPy or numba is time,
never a failure.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
import threading
from types import ModuleType
from typing import Any

#: name -> (module holding it without its package's __init__, the public module it is also in)
_HOMES = {
    "ConvexHull": ("scipy.spatial._qhull", "scipy.spatial"),
    "QhullError": ("scipy.spatial._qhull", "scipy.spatial"),
    "_Qhull": ("scipy.spatial._qhull", "scipy.spatial._qhull"),  # the low-level class `quality.hull_arrays` calls
    "cKDTree": ("scipy.spatial._ckdtree", "scipy.spatial"),
}
#: loaded before numba's CPU target so that its BLAS check does not import scipy.linalg
_BLAS = ("scipy.linalg.cython_blas", "scipy.linalg.cython_lapack")
_LOCK = threading.RLock()
#: names taken from the ordinary import because the lean one failed (see the module docstring)
FALLBACKS: list[str] = []


class _Attach(importlib.abc.MetaPathFinder):
    """When a package whose submodules were loaded here is imported for real, give it those
    submodules as attributes (the import system sets them only when it loads a submodule itself)."""

    def __init__(self) -> None:
        self.children: dict[str, dict[str, ModuleType]] = {}

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> importlib.machinery.ModuleSpec | None:
        if fullname not in self.children:
            return None
        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        loader = None if spec is None else spec.loader
        if loader is None or not hasattr(loader, "exec_module"):
            return None  # found elsewhere: the package is imported as usual, without the attributes
        run = loader.exec_module

        def exec_module(module: ModuleType) -> None:
            run(module)
            for name, child in self.children.pop(fullname, {}).items():
                if not hasattr(module, name):
                    setattr(module, name, child)

        loader.exec_module = exec_module  # type: ignore[method-assign]  # this spec's own loader
        return spec


_ATTACH = _Attach()


def load_submodule(name: str) -> ModuleType:
    """Module `name` (``package.child``), without running ``package/__init__.py`` when the package
    is not imported yet; ImportError when it cannot be found or loaded that way."""
    with _LOCK:
        if name in sys.modules:
            return sys.modules[name]
        parent, _, child = name.rpartition(".")
        if parent in sys.modules:
            return importlib.import_module(name)  # the package is there: nothing to save
        grandparent = parent.rpartition(".")[0]
        above = importlib.import_module(grandparent).__path__ if grandparent else None
        package = importlib.machinery.PathFinder.find_spec(parent, above)  # found, not imported
        locations = None if package is None else package.submodule_search_locations
        spec = None if locations is None else importlib.machinery.PathFinder.find_spec(name, list(locations))
        if spec is None or spec.loader is None:
            raise ImportError(f"{name} not found beside {parent}'s __init__", name=name)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            sys.modules.pop(name, None)
            raise
        if _ATTACH not in sys.meta_path:
            sys.meta_path.insert(0, _ATTACH)
        _ATTACH.children.setdefault(parent, {})[child] = module
        return module


def _lean(name: str) -> Any:
    """`name` from its extension module (see `_HOMES`), loaded by `load_submodule` (after
    SciPy's LAPACK module, which Qhull's module imports)."""
    preload_blas()
    return getattr(load_submodule(_HOMES[name][0]), name)


def _ordinary(name: str) -> Any:
    """`name` by the ordinary import of its public module."""
    return getattr(importlib.import_module(_HOMES[name][1]), name)


def get(name: str) -> Any:
    """SciPy's `name` (a key of `_HOMES`), the lean way when it works, else the ordinary way."""
    with _LOCK:
        try:
            value = _lean(name)
        except Exception:  # SciPy's layout changed, or a loader refused: the ordinary import
            FALLBACKS.append(name)
            value = _ordinary(name)
        globals()[name] = value
        return value


def preload_blas() -> None:
    """Load SciPy's BLAS and LAPACK modules so that numba's CPU target finds them loaded (it
    imports ``scipy.linalg.cython_blas`` to see whether BLAS is there); a failure changes nothing."""
    for name in _BLAS:
        try:
            load_submodule(name)
        except Exception:  # numba's own import then runs (and imports scipy.linalg)
            FALLBACKS.append(name)


def njit(*args: Any, **kwargs: Any) -> Any:
    """numba's ``njit``, imported when first used, with SciPy's BLAS module loaded first; kernels
    cached on disk are loaded by `quicken`'s loader."""
    preload_blas()
    from numba import njit as numba_njit

    if len(args) == 1 and not kwargs and callable(args[0]):  # bare ``njit(fn)``
        return quicken(numba_njit(args[0]))
    decorate = numba_njit(*args, **kwargs)
    return lambda fn: quicken(decorate(fn))


#: kernels whose quick load failed and were loaded (or compiled) numba's own way instead
QUICK_FALLBACKS: list[str] = []


def quicken(dispatcher: Any) -> Any:
    """`dispatcher` (a numba ``njit`` dispatcher with ``cache=True``) loading its cached machine code
    without first setting up numba's whole CPU target.

    Before numba loads a kernel from its disk cache it "refreshes" the CPU target: it imports and
    installs every typing and lowering registry (numba.np.arraymath, numba.cpython.*, ...), about
    0.15 s, which only compiling needs: the cached object code is linked as it is. This loader
    initialises only numba's runtime (memory management, which the kernels' arrays use) and loads
    the kernel; a cache miss or any failure refreshes the target as numba would and lets numba
    compile, which refreshes it too. A numba without these internals keeps its own loader.
    """
    try:
        from numba.core.caching import FunctionCache
        from numba.core.runtime import rtsys
    except ImportError:
        return dispatcher
    cache = getattr(dispatcher, "_cache", None)
    needed = ("_load_overload", "_guard_against_spurious_io_errors", "load_overload")
    if type(cache) is not FunctionCache or not all(hasattr(cache, name) for name in needed):
        return dispatcher
    name = getattr(dispatcher, "__name__", "?")

    def load_overload(sig: Any, target_context: Any) -> Any:
        try:
            rtsys.initialize(target_context)
            with cache._guard_against_spurious_io_errors():
                data = cache._load_overload(sig, target_context)
            if data is not None:
                return data
        except Exception:  # numba's internals differ: numba's own set-up, then it compiles
            QUICK_FALLBACKS.append(name)
        target_context.refresh()
        return None

    cache.load_overload = load_overload
    return dispatcher


def __getattr__(name: str) -> Any:  # PEP 562: ConvexHull, QhullError, cKDTree on first use
    if name in _HOMES:
        return get(name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
