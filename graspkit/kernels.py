"""graspkit's numba kernels: each compiled once, for one signature, into numba's on-disk cache.

A kernel is declared with `kernel(signature, **options)`. Nothing of numba is imported until a
kernel is first called (``graspkit --help`` and ``graspkit plugins`` need no numba); then that
kernel, and the kernels it calls, become numba dispatchers for their one signature (numba's own
``njit`` with ``cache=True``), loaded from numba's cache or compiled into it. One signature per
kernel means one specialisation: no second copy for a literal argument or an omitted default,
and a run compiles only the kernels it calls.

`warm` compiles every kernel ahead (``graspkit warm``, run by ``scripts/setup.sh``). When a
kernel is about to be compiled rather than loaded, `announce` logs one warning on the
``graspkit`` logger, once per process: without logging configured, Python prints it as one line
on stderr, in the command line and in a notebook alike; a program that configures logging gets
it through its own handlers (``logging.getLogger("graspkit").setLevel(logging.ERROR)`` silences it).
"""

from __future__ import annotations

import functools
import inspect
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

LOG = logging.getLogger("graspkit")

#: seconds a cold compile of every kernel takes, its CPU time in `bench/bench_compile.py` (docs/performance-startup.md)
COMPILE_ALL_S = 6

#: numba options of every kernel unless it says otherwise: no C-callable wrapper (numba makes one
#: for every function by default, for ctypes/cffi callers and first-class function values, which
#: graspkit has none of; it is code to optimise and compile: 0.4 s of a cold compile of all kernels)
DEFAULTS: dict[str, Any] = {"no_cfunc_wrapper": True}

NOTICE = "graspkit: compiling numba kernels once (about {seconds:.0f} s; `graspkit warm` does this ahead)"


@dataclass(eq=False)
class Kernel:
    """One kernel: its Python source, its one signature, numba options, and its dispatcher once made."""

    fn: Callable[..., Any]
    signature: str
    options: dict[str, Any]
    dispatcher: Any = None

    @property
    def name(self) -> str:
        return self.fn.__name__

    def callees(self) -> list[Kernel]:
        """The kernels this kernel's code calls (its global names that are kernels)."""
        names = set(self.fn.__code__.co_names)
        return [k for k in KERNELS.values() if k.name in names and k.fn.__globals__ is self.fn.__globals__]


#: every kernel, by qualified name (module.function)
KERNELS: dict[str, Kernel] = {}
_LOCK = threading.RLock()
_ANNOUNCED = [False]


def _key(fn: Callable[..., Any]) -> str:
    return f"{fn.__module__}.{fn.__name__}"


def kernel(signature: str, **options: Any) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Declare `fn` a kernel of `signature` (numba's string form, e.g. ``"float64(float64[:, ::1])"``)
    with numba ``njit`` `options`; calls are made with every argument (defaults filled in here).

    ``locals`` names numba types by their names in ``numba.types`` (``{"count": "int64"}``), so that
    declaring a kernel imports no numba. A counter or flag started from a literal (``count = 0``,
    ``found = False``) is typed as that literal first and widened once per loop level it is
    updated in, each widening one more pass of numba's type inference over every call in the
    kernel; declared, it is typed once (the same machine code)."""

    def register(fn: Callable[..., Any]) -> Callable[..., Any]:
        entry = Kernel(fn, signature, options)
        KERNELS[_key(fn)] = entry
        params = list(inspect.signature(fn).parameters.values())
        defaults = tuple(p.default for p in params)

        @functools.wraps(fn)
        def call(*args: Any) -> Any:
            dispatcher = entry.dispatcher or dispatch(entry)
            if len(args) < len(params):
                args = args + defaults[len(args) :]
            return dispatcher(*args)

        call.kernel = entry  # type: ignore[attr-defined]
        return call

    return register


def dispatch(entry: Kernel) -> Any:
    """`entry`'s numba dispatcher, made (loaded from numba's cache, or compiled) with its callees
    first. A callee's dispatcher replaces its name in the module (numba compiles the caller against
    it); a kernel only Python calls keeps its Python name, which fills in default arguments."""
    with _LOCK:
        if entry.dispatcher is not None:
            return entry.dispatcher
        for callee in entry.callees():  # numba resolves them by name: the caller's globals name the dispatchers
            entry.fn.__globals__[callee.name] = dispatch(callee)
        if not _ANNOUNCED[0] and not cached(entry):
            _ANNOUNCED[0] = True
            announce()
        from numba import njit, types

        options = {**DEFAULTS, **entry.options}
        if "locals" in options:  # numba's types by name: numba is imported only here
            options["locals"] = {var: _numba_type(types, entry, var, name) for var, name in options["locals"].items()}
        entry.dispatcher = njit(entry.signature, cache=True, nogil=True, **options)(entry.fn)
        return entry.dispatcher


def _numba_type(types: Any, entry: Kernel, var: str, name: str) -> Any:
    """The numba type called `name` (``"int64"``), declared for local `var` of `entry`."""
    found = getattr(types, name, None)
    if not isinstance(found, types.Type):
        raise ValueError(f"kernel {entry.name}: locals: {var}: {name!r} is not a numba type")
    return found


def announce() -> None:
    """The one line saying that this process compiles kernels, before it does."""
    LOG.warning(NOTICE.format(seconds=COMPILE_ALL_S))


def cached(entry: Kernel) -> bool:
    """Whether numba's on-disk cache holds `entry` for its signature (and its current source), read
    from numba's cache index without changing anything; True when that cannot be told, so that a
    numba whose cache layout differs gets no false notice (it then compiles silently)."""
    try:
        from numba import typeof  # noqa: F401  (numba's types, so that the index unpickles)
        from numba.core import sigutils
        from numba.core.caching import FunctionCache

        args, _ = sigutils.normalize_signature(entry.signature)
        index = FunctionCache(entry.fn)._cache_file._load_index()
        return any(key[0] in (entry.signature, args) for key in index)
    except Exception:  # noqa: BLE001 (numba's internals differ: say nothing rather than guess)
        return True


@dataclass(frozen=True)
class Warmed:
    """What `warm` did for one kernel: compiled or loaded from the cache, and how long it took."""

    name: str
    compiled: bool
    seconds: float  #: wall time
    cpu_seconds: float  #: this process's CPU time (less sensitive to other jobs on the machine)


def warm(progress: Callable[[Warmed], None] | None = None) -> list[Warmed]:
    """Make every kernel's dispatcher (compiling those not in numba's cache), callees first;
    `progress` sees each as it is done."""
    from graspkit import bounds, certification  # noqa: F401  (the modules that declare kernels)

    done: list[Warmed] = []
    _ANNOUNCED[0] = True  # the caller says what it does
    for entry in [k for top in list(KERNELS.values()) for k in _closure(top)]:
        if entry.dispatcher is not None:
            continue
        t0, c0 = time.perf_counter(), time.process_time()
        compiled = not cached(entry)
        dispatch(entry)
        done.append(Warmed(_key(entry.fn), compiled, time.perf_counter() - t0, time.process_time() - c0))
        if progress is not None:
            progress(done[-1])
    return done


def _closure(entry: Kernel) -> list[Kernel]:
    """`entry` and every kernel it calls, directly or not, callees first."""
    out: list[Kernel] = []

    def visit(k: Kernel) -> None:
        if k in out:
            return
        for callee in k.callees():
            visit(callee)
        out.append(k)

    visit(entry)
    return out
