"""The `graspkit` command line: thin callers of the Python facade (`graspkit.api`).

Every option is declared once (`options`: its flag, range and help) and maps to one `Settings`
field, so `run`, `sample`, `close`, `view` and `batch` share names, defaults and checks
(`options.settings_from`). `app` holds the typer application and the entry point `main`;
`commands` the commands. Heavy libraries are imported by the commands that use them, so
`graspkit --help` starts fast.
"""

from graspkit.batching.command import batch_command
from graspkit.cli import certify as _certify  # noqa: F401 (registers `graspkit certify`)
from graspkit.cli import commands
from graspkit.cli.app import app, interrupted, main
from graspkit.cli.serve import serve_command
from graspkit.cli.warm import warm_command

app.command("batch")(batch_command)
app.command("serve")(serve_command)
app.command("warm")(warm_command)

__all__ = ["app", "commands", "interrupted", "main"]
