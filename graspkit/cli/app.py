"""The typer application and its entry point: usage errors and interrupts are one line."""

from __future__ import annotations

import sys
from typing import Any

import typer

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
    """Usage-error and abort classes of the click typer runs on (typer >= 0.24 vendors its own)."""
    import click

    usage: list[type[Exception]] = [click.exceptions.UsageError]
    abort: list[type[BaseException]] = [click.exceptions.Abort]
    try:
        from typer._click import exceptions as vendored

        usage.append(vendored.UsageError)
        abort.append(typer.Abort)
    except ImportError:
        pass
    return tuple(usage), tuple(abort)


def main() -> None:
    """Entry point: every usage error is one line on stderr and exit code 2 (not click's usage box)."""
    import signal

    signal.signal(signal.SIGINT, _on_sigint)
    usage, abort = _click_exceptions()
    try:
        code = app(standalone_mode=False)
    except usage as exc:
        if type(exc).__name__ == "NoArgsIsHelpError":  # bare `graspkit`: the help was wanted
            typer.echo(exc.ctx.get_help() if exc.ctx is not None else "", err=True)
            sys.exit(2)
        where = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
        typer.echo(f"graspkit: error: {' '.join(exc.format_message().split())}{where}", err=True)
        sys.exit(2)
    except (KeyboardInterrupt, *abort):
        typer.echo("graspkit: interrupted", err=True)
        sys.exit(130)
    sys.exit(code if isinstance(code, int) else 0)
