"""The command-line options: the settings' options generated from their declarations
(`graspkit.settings.Spec`), and the options that are no setting (output, rendering), declared here once.

A command that takes settings is decorated with `settings_options`: it gets one option per
setting (flag, type, range, default, help and help panel from the declaration), receives them as
``**given`` and turns them into checked `Settings` with `settings_from`::

    @app.command()
    @settings_options(exclude=("workers",))
    def mine(mesh: MeshArg = None, quiet: Quiet = False, **given: Any) -> None:
        settings = settings_from(given)

typer reads the generated ``__signature__`` (`inspect.signature`), nothing of typer is patched.
"""

from __future__ import annotations

import inspect
import typing
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer
from typer.models import ArgumentInfo

from graspkit.errors import GraspkitError
from graspkit.settings import DEFAULTS, SPECS, STRATEGY, Settings, Spec

F = TypeVar("F", bound=Callable[..., Any])

#: help panels of the options that are no setting
OUTPUT = "Output"

# --------------------------------------------------------------------------- options that are no setting

MeshArg = Annotated[
    Path | None, typer.Argument(help="OFF, PLY, OBJ or STL mesh (default: the shipped meshes/bean.off).")
]
JsonOut = Annotated[
    str | None,
    typer.Option("--json", help="Write the result as JSON to PATH ('-' for stdout).", rich_help_panel=OUTPUT),
]
Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="No progress or summary.", rich_help_panel=OUTPUT)]
ReportDir = Annotated[
    str | None,
    typer.Option("--report", help="Also write a PNG + index.html report into DIR.", rich_help_panel=OUTPUT),
]
Renderer = Annotated[
    str,
    typer.Option(
        "--renderer", help="3D renderer: 'auto' (first that works), open3d, osmesa, plugins.", rich_help_panel=OUTPUT
    ),
]
Width = Annotated[int, typer.Option("--width", min=64, max=8192, help="Image width in pixels.", rich_help_panel=OUTPUT)]
Height = Annotated[
    int, typer.Option("--height", min=64, max=8192, help="Image height in pixels.", rich_help_panel=OUTPUT)
]

# --------------------------------------------------------------------------- the settings' options, generated


def cli_name(name: str, optional: bool = False) -> str:
    """The command function's parameter of setting `name` (a negated bool's: its flag, e.g. no_collision)."""
    spec = SPECS[name]
    if name == "options":
        return "opt"
    if spec.negated and not optional:
        return spec.flag.lstrip("-").replace("-", "_")
    return name


def _option(name: str, spec: Spec, optional: bool) -> inspect.Parameter:
    """The typer option of one setting, as a keyword-only parameter with an ``Annotated`` type."""
    decls: tuple[str, ...] = spec.flags
    kind: Any = {STRATEGY: str, dict: list[str]}.get(spec.kind, spec.kind)
    default: Any = getattr(DEFAULTS, name)
    helptext = spec.help
    if spec.kind is bool and spec.negated:
        if optional:  # both forms, unset by default: --collision/--no-collision
            decls = (f"--{spec.flag[len('--no-') :]}/{spec.flag}", *spec.flags[1:])
        else:
            default = False
    if name == "options":
        default = []
    extra: dict[str, Any] = {}
    if spec.kind in (int, float) and spec.parse_range:
        if spec.low is not None and not spec.low_open:
            extra["min"] = spec.low
        if spec.high is not None and not spec.high_open:
            extra["max"] = spec.high
    if optional:
        if spec.negated and spec.label:
            helptext = spec.label[0].upper() + spec.label[1:] + "."
        helptext = f"{helptext.rstrip('.')} (default: the result's, or {_shown(getattr(DEFAULTS, name))})."
        default = None
    if optional or spec.optional:
        kind = kind | None
    info = typer.Option(*decls, help=helptext, rich_help_panel=spec.panel, metavar=spec.metavar, **extra)
    return inspect.Parameter(
        cli_name(name, optional), inspect.Parameter.KEYWORD_ONLY, default=default, annotation=Annotated[kind, info]
    )


def _shown(value: Any) -> str:
    if isinstance(value, bool):
        return "on" if value else "off"
    return str(value)


def _is_argument(p: inspect.Parameter) -> bool:
    if isinstance(p.default, ArgumentInfo):
        return True
    return typing.get_origin(p.annotation) is Annotated and any(
        isinstance(a, ArgumentInfo) for a in typing.get_args(p.annotation)[1:]
    )


def settings_options(
    *, include: Iterable[str] | None = None, exclude: Iterable[str] = (), optional: bool = False
) -> Callable[[F], F]:
    """Give a command one typer option per setting (all, those in `include`, minus `exclude`).

    The command takes them as ``**given`` (pass that to `settings_from`). Its own arguments come
    first in ``--help``, then the settings (grouped in their help panels), then its own options.
    `optional`: every option defaults to None (not given), for commands that take their defaults
    from elsewhere (the viewer: from a result); `overrides_from` gives the ones that were given.
    """
    wanted = set(SPECS) if include is None else set(include)
    unknown = (wanted | set(exclude)) - set(SPECS)
    if unknown:
        raise TypeError(f"settings_options: unknown settings {sorted(unknown)}")
    names = [n for n in SPECS if n in wanted and n not in set(exclude)]

    def wrap(func: F) -> F:
        sig = inspect.signature(func)
        hints = typing.get_type_hints(func, include_extras=True)
        own = [
            p.replace(kind=inspect.Parameter.KEYWORD_ONLY, annotation=hints.get(p.name, p.annotation))
            for p in sig.parameters.values()
            if p.kind is not inspect.Parameter.VAR_KEYWORD
        ]
        if len(own) == len(sig.parameters):
            raise TypeError(f"settings_options: {func.__name__} must take **given for the settings")
        generated = [_option(n, SPECS[n], optional) for n in names]
        clash = {p.name for p in own} & {p.name for p in generated}
        if clash:
            raise TypeError(f"settings_options: {func.__name__} declares {sorted(clash)} itself; exclude them")
        arguments = [p for p in own if _is_argument(p)]
        rest = [p for p in own if not _is_argument(p)]
        func.__signature__ = sig.replace(parameters=[*arguments, *generated, *rest])  # type: ignore[attr-defined]
        return func

    return wrap


def overrides_from(given: Mapping[str, Any], optional: bool = False) -> dict[str, Any]:
    """The `Settings` fields of a command's generated options (negated flags turned round; the
    ``--opt`` pairs are left to `settings_from`); options left at None are not given."""
    out: dict[str, Any] = {}
    for name, spec in SPECS.items():
        key = cli_name(name, optional)
        if name == "options" or key not in given or given[key] is None:
            continue
        value = given[key]
        if spec.negated and not optional:
            if not value:
                continue
            value = False
        out[name] = value
    return out


def settings_from(given: Mapping[str, Any], **fixed: Any) -> Settings:
    """The checked `Settings` of a command's generated options (`settings_options`) and `fixed`
    fields, ``--opt`` pairs parsed for the chosen strategies; errors name the flag."""
    try:
        s = Settings(**{**overrides_from(given), **fixed}).check()
        opt = given.get("opt")
        if opt:
            from graspkit.plugin import registry

            selected = {g: n for g, n in s.selected().items() if isinstance(n, str)}
            for group, name in selected.items():
                registry.get(group, name).load()  # an unknown strategy is named before its options
            s = s.replace(options=registry.parse_opts(opt, selected))
    except GraspkitError as exc:
        raise flagged(exc) from None
    return s


def flagged(exc: GraspkitError, **flags: str) -> GraspkitError:
    """`exc` with the Python keyword it names replaced by the command's flag: a setting's
    (``mu: ...`` as ``--mu: ...``) or one of the command's own, given as ``keyword="--flag"``
    (``gap="--gap"``). Errors naming a file or anything else are left as they are."""
    spec = SPECS.get(exc.source)
    name = flags.get(exc.source) or (spec.flag if spec is not None else None)
    return exc if name is None else GraspkitError(name, exc.problem)


def fail(message: str, code: int = 2) -> None:
    """The one-line error on stderr and exit `code`."""
    typer.echo(f"graspkit: error: {message}", err=True)
    raise typer.Exit(code)


def echo_err(msg: str) -> None:
    typer.echo(msg, err=True)
