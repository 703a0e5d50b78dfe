"""The `graspkit serve` command: start the grasp service (`graspkit.serve`) and print its URL when warm."""

from __future__ import annotations

import ipaddress
import os
import signal
import socket
from pathlib import Path
from typing import Annotated, Any

import typer

from graspkit.cli.options import fail
from graspkit.errors import GraspkitError

Host = Annotated[str, typer.Option("--host", help="Address to bind; anything but loopback needs --token-file.")]
Port = Annotated[int, typer.Option("--port", min=0, max=65535, help="TCP port (0: any free port, printed).")]
Workers = Annotated[int, typer.Option("--workers", min=0, help="Search processes (0: one per core).")]
MeshRoot = Annotated[
    list[Path] | None,
    typer.Option("--mesh-root", help="Folder whose mesh files requests may name by path; repeatable (default: none)."),
]
TokenFile = Annotated[
    Path | None, typer.Option("--token-file", help="File holding the bearer token every /v1 request must send.")
]
MaxUpload = Annotated[
    float, typer.Option("--max-upload-mb", min=0.001, help="Largest request body (upload, arrays), MB.")
]
CacheMb = Annotated[
    float, typer.Option("--cache-mb", min=0, help="Memory for prepared meshes, MB, shared by the workers.")
]
Grace = Annotated[
    float, typer.Option("--grace", min=0, help="Seconds a search running at SIGTERM may take to finish (then 503).")
]
Timeout = Annotated[
    float | None, typer.Option("--timeout", min=0.001, help="Seconds a search may take before it is stopped (504).")
]


def loopback(host: str) -> bool:
    """Whether `host` is a loopback address (or ``localhost``)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def read_token(path: Path) -> str:
    """The token in `path` (surrounding whitespace removed); GraspkitError if unreadable or empty."""
    try:
        token = path.read_text().strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise GraspkitError(str(path), f"cannot read the token file: {exc}") from None
    if len(token) < 16 or any(c.isspace() for c in token):
        raise GraspkitError(str(path), "the token must be one word of at least 16 characters")
    return token


def serve_command(
    host: Host = "127.0.0.1",
    port: Port = 8765,
    workers: Workers = 0,
    mesh_root: MeshRoot = None,
    token_file: TokenFile = None,
    max_upload_mb: MaxUpload = 64.0,
    cache_mb: CacheMb = 512.0,
    timeout: Timeout = None,
    grace: Grace = 10.0,
) -> None:
    """Serve grasp synthesis over HTTP/JSON with warm worker processes (see docs/serve.md).

    Prints one line with the URL once every worker is warm. SIGTERM or Ctrl-C stops it with exit
    code 0: a search still running gets --grace seconds to finish, then it is cancelled (503), as are
    the queued ones at once.
    """
    try:
        from graspkit import extras

        uvicorn = extras.require("uvicorn", "serve", "graspkit serve")
        from graspkit.serve.app import Config, create_app
        from graspkit.serve.pool import Pool

        if not loopback(host) and token_file is None:
            raise GraspkitError(
                "--host", f"{host} is not a loopback address: give --token-file so requests need a token"
            )
        token = None if token_file is None else read_token(token_file)
        roots = []
        for root in mesh_root or ():
            real = Path(os.path.realpath(root))
            if not real.is_dir():
                raise GraspkitError(str(root), "--mesh-root must be an existing folder")
            roots.append(real)
        n = workers or (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)  # so asyncio sets TCP_NODELAY
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError as exc:
            raise GraspkitError("--port", f"cannot listen on {host}:{port}: {exc.strerror}") from None
        sock.listen(128)
    except GraspkitError as exc:
        fail(str(exc))
        return
    bound = sock.getsockname()[1]
    shown = f"[{host}]" if family == socket.AF_INET6 else host
    url = f"http://{shown}:{bound}"

    def ready() -> None:
        typer.echo(f"graspkit serve: listening on {url} ({n} worker(s); API docs at {url}/docs)")

    config = Config(workers=n, mesh_roots=tuple(roots), token=token, max_upload=int(max_upload_mb * (1 << 20)),
                    cache_bytes=int(cache_mb * (1 << 20)), timeout=timeout, ready=ready)  # fmt: skip
    pool = Pool(n, config.cache_bytes // n)
    try:
        pool.start()
    except RuntimeError as exc:
        sock.close()
        fail(f"graspkit serve: the worker processes did not start: {exc}", 1)

    class Server(uvicorn.Server):  # type: ignore[misc,name-defined]
        """uvicorn's server; a stop signal also starts the pool's grace period, so that a search
        still running after `grace` seconds is cancelled and its request answered (503)."""

        def handle_exit(self, sig: int, frame: Any) -> None:
            pool.stop(grace)
            super().handle_exit(sig, frame)

    server = Server(uvicorn.Config(create_app(config, pool), log_level="warning", lifespan="on",
                                   timeout_graceful_shutdown=int(grace) + 5))  # fmt: skip
    # uvicorn re-raises the signal that stopped it once it has shut down; a stop asked for is a clean exit
    stopped = {sig: signal.signal(sig, lambda *_: None) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        server.run(sockets=[sock])
    finally:
        pool.close()
        sock.close()
        for sig, handler in stopped.items():
            signal.signal(sig, handler)
    if not server.started:
        fail("the service did not start (see the messages above)", 1)
