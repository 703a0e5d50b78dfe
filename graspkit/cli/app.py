"""The typer application and its entry point: usage errors and interrupts are one line."""

from __future__ import annotations

import atexit
import os
import sys
import threading
from typing import Annotated, Any

import typer

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Multilevel contact-level grasp synthesis on triangle meshes (Hang et al., ICRA 2014).",
)


def _print_version(value: bool) -> None:
    if value:
        from graspkit import __version__

        typer.echo(f"graspkit {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool | None,
        typer.Option("--version", callback=_print_version, is_eager=True, help="Print graspkit's version and exit."),
    ] = None,
) -> None:
    """Multilevel contact-level grasp synthesis on triangle meshes (Hang et al., ICRA 2014)."""


_INTERRUPT_SAID = [False]


def say_interrupted() -> None:
    """'graspkit: interrupted' on stderr, once per process (a command and `main` may both see the Ctrl-C)."""
    if not _INTERRUPT_SAID[0]:
        _INTERRUPT_SAID[0] = True
        typer.echo("graspkit: interrupted", err=True)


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

    Tearing down what a run imported (numba and its compiled kernels, SciPy, fcl, ...) costs a
    cached run on the bean about 0.25 s of CPU, 15-20% of it (``bench/bench_exit.py``,
    docs/performance-startup.md). Instead the exit handlers run (threads joined, atexit
    callbacks, e.g. multiprocessing's), the standard streams are flushed and the process exits
    with `main`'s code, as `sys.exit` would have. Only here, in the program's own exit: `main`
    called from Python (and every library function) returns or raises SystemExit as usual.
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
            if stream is not None:  # None: the stream was closed when the program started (``>&-``)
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
            say_interrupted()
            sys.exit(130)
        raise
    if code == 130:  # a Ctrl-C typer itself turned into exit code 130 (while parsing), or a command's
        say_interrupted()
    sys.exit(code if isinstance(code, int) else 0)
