"""The typer application and its entry point: usage errors and interrupts are one line."""

from __future__ import annotations

import atexit
import os
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import typer

#: `unchanged`'s answer when typer's own converter has to decide
CONVERT: Any = object()


def unchanged(descriptor: Any, value: Any, param: Any = None, ctx: Any = None) -> Any:
    """What typer's converter returns for `value`, when that is known without building it, else CONVERT.

    typer converts every value with a pydantic TypeAdapter, and the first one imports pydantic
    (about 0.06 s), although most values a command sees need no conversion: its defaults and
    its text options. Known here: a str for a str parameter, a bool for a bool one, an int or a
    float of the declared type within the declared bounds, a list of str for a list[str]
    parameter, each returned as it is (pydantic's lax validation returns them unchanged), and a
    str for a plain Path parameter, which becomes ``Path(value)`` (what pydantic makes of any
    str) and then goes through typer's own path checks. Anything else (a number given as text,
    a bound crossed, parsers, files, choices, other types, a typer without these internals) is
    left to typer. `tests/test_cli.py` checks the answers against typer's converters.
    """
    try:
        info, kind = descriptor.parameter_info, descriptor.annotation
        if info.parser is not None or descriptor.file_annotation is not None:
            return CONVERT
        if kind in (str, bool) and type(value) is kind:
            return value
        if kind in (int, float) and type(value) is kind and not info.clamp:
            inside = (info.min is None or value >= info.min) and (info.max is None or value <= info.max)
            return value if inside else CONVERT
        if kind == list[str] and type(value) in (list, tuple) and all(type(v) is str for v in value):
            return list(value)
        if kind is Path and info.path_type is None and type(value) is str:
            from typer._param_types import coerce_cli_path

            return coerce_cli_path(Path(value), info, path_type=Path, param=param, ctx=ctx)
    except (AttributeError, ImportError, TypeError):  # typer's internals differ: its converter decides
        return CONVERT
    return CONVERT


def _defer_typer_adapters() -> None:
    """Let typer build a parameter's converter when a value needs converting, not before.

    typer (0.25 and later) builds a pydantic TypeAdapter for every parameter it processes, even
    when the value is None and nothing is converted (the --help flag of every command), and the
    first one imports pydantic (0.1-0.2 s): `graspkit plugins` paid that for nothing. The
    converter typer would build is built on first use instead, and not at all for a value
    `unchanged` knows the result for, so every value is converted, and every bad value
    reported, exactly as before. A typer without these internals is left as it is.
    """
    try:
        from typer import core as typer_core
        from typer._coercion import RuntimeParam
    except ImportError:
        return
    build = getattr(typer_core, "build_runtime_param", None)
    if build is None or getattr(build, "deferred", False) or not hasattr(RuntimeParam, "_coerce_value"):
        return

    @dataclass(frozen=True)
    class Deferred(RuntimeParam):  # type: ignore[misc]
        descriptor: Any = None
        built: list[Any] = field(default_factory=list)

        def _coerce_value(self, value: Any, param: Any, ctx: Any) -> Any:
            if not self.built:
                known = unchanged(self.descriptor, value, param, ctx)
                if known is not CONVERT:
                    return known
                self.built.append(build(self.descriptor))
            return self.built[0]._coerce_value(value, param=param, ctx=ctx)

    def deferred(descriptor: Any) -> Any:
        return Deferred(
            parameter_info=descriptor.parameter_info, annotation=descriptor.annotation, descriptor=descriptor
        )

    deferred.deferred = True  # type: ignore[attr-defined]
    deferred.typers_own = build  # type: ignore[attr-defined]  # typer's builder (tests compare with it)
    typer_core.build_runtime_param = deferred


_defer_typer_adapters()

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Multilevel contact-level grasp synthesis on triangle meshes (Hang et al., ICRA 2014).",
)


_SIGINT_SEEN = [False]


def _on_sigint(signum: int, frame: Any) -> None:
    """Ctrl-C: remember it (a C extension may turn the KeyboardInterrupt into another error), raise."""
    _SIGINT_SEEN[0] = True
    raise KeyboardInterrupt


def interrupted(exc: BaseException) -> bool:
    """Whether a Ctrl-C is behind `exc`: one arrived, or a KeyboardInterrupt is in its chain."""
    if _SIGINT_SEEN[0]:
        return True
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return True
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return False


def _click_exceptions() -> tuple[tuple[type[Exception], ...], tuple[type[BaseException], ...]]:
    """Usage-error and abort classes of the click typer runs on (typer >= 0.24 vendors its own),
    and of the click package when it is imported (nothing can raise its errors before that, and
    importing it costs about 0.01 s)."""
    usage: list[type[Exception]] = []
    abort: list[type[BaseException]] = []
    try:
        from typer._click import exceptions as vendored

        usage.append(vendored.UsageError)
        abort.append(typer.Abort)
    except ImportError:
        import click  # a typer on the click package: imported with typer
    if "click" in sys.modules:
        click = sys.modules["click"]
        usage.append(click.exceptions.UsageError)
        abort.append(click.exceptions.Abort)
    return tuple(usage), tuple(abort)


#: set by a command whose process may end without the interpreter's teardown (`run_program`)
_FAST_EXIT = [False]


def fast_exit() -> None:
    """Let `run_program` end this command's process at once: for commands that only compute and
    write files (no windows, renderers or clusters whose own clean-up may race a quick exit)."""
    _FAST_EXIT[0] = True


def run_program() -> None:
    """The `graspkit` program: `main`, then, for a command that allowed it (`fast_exit`), the
    process ends without tearing the interpreter down.

    Tearing down what a run imported (numba and its compiled kernels, SciPy, fcl, ...) took about
    0.5 s after every command had finished. Instead the exit handlers run (threads joined, atexit
    callbacks, e.g. multiprocessing's), the standard streams are flushed and the process exits
    with `main`'s code, as `sys.exit` would have. Only for the program itself: `main` called from
    Python still raises SystemExit.
    """
    try:
        main()
        code: Any = 0
    except SystemExit as exc:
        if not _FAST_EXIT[0]:
            raise
        code = exc.code
    if not _FAST_EXIT[0]:
        return
    shutdown = getattr(threading, "_shutdown", None)  # what the interpreter does first at exit
    if shutdown is not None:
        shutdown()
    atexit._run_exitfuncs()
    if code is None:
        code = 0
    elif not isinstance(code, int):  # sys.exit("message"): the message on stderr, exit code 1
        sys.stderr.write(f"{code}\n")
        code = 1
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: nothing more can be said
            pass
    os._exit(code & 0xFF if code >= 0 else 1)


def main() -> None:
    """Entry point: every usage error is one line on stderr and exit code 2 (not click's usage box)."""
    import signal

    signal.signal(signal.SIGINT, _on_sigint)
    try:
        code = app(standalone_mode=False)
    except BaseException as exc:
        usage, abort = _click_exceptions()  # after the command: it may have imported click
        if isinstance(exc, usage):
            if type(exc).__name__ == "NoArgsIsHelpError":  # bare `graspkit`: the help was wanted
                typer.echo(exc.ctx.get_help() if exc.ctx is not None else "", err=True)
                sys.exit(2)
            where = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
            typer.echo(f"graspkit: error: {' '.join(exc.format_message().split())}{where}", err=True)
            sys.exit(2)
        if isinstance(exc, (KeyboardInterrupt, *abort)):
            typer.echo("graspkit: interrupted", err=True)
            sys.exit(130)
        raise
    sys.exit(code if isinstance(code, int) else 0)
