"""Writing a report whole or not at all: built in a temporary directory, then swapped into place."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from typing import Any

from graspkit import render as rd
from graspkit.errors import GraspkitError
from graspkit.hierarchy import Hierarchy
from graspkit.report.document import Report
from graspkit.report.figures import annotate, build_jobs, render_jobs
from graspkit.report.html import index_html
from graspkit.report.plots import plots


def write(
    doc: dict[str, Any],
    hierarchy: Hierarchy,
    out_dir: str,
    renderer: str = "auto",
    width: int = 800,
    height: int = 600,
    log: Callable[[str], None] = lambda msg: None,
) -> Report:
    """Write the report into `out_dir` (created if needed) atomically: all files or none."""
    check_out_dir(out_dir)
    if renderer != "auto" and renderer not in rd.available():
        raise GraspkitError(
            "--renderer", f"unknown renderer {renderer!r}; available: auto, {', '.join(rd.available())}"
        )
    parent = os.path.dirname(os.path.abspath(out_dir))
    remove_stale(parent)
    tmp = tempfile.mkdtemp(prefix=f".graspkit-report-{os.getpid()}-", dir=parent)
    try:
        report = Report(out_dir)
        jobs = build_jobs(doc, hierarchy, width, height, report)
        images = render_jobs(jobs, renderer, report, log)
        for name, (_, camera, caption, labels, extra) in jobs.items():
            if images is None:
                break
            img = annotate(images[name], caption, labels)
            if extra is not None:
                extra(img)
            img.save(os.path.join(tmp, name), optimize=False)
            report.files.append(name)
            report.cameras[name] = camera
        if images is None:
            report.cameras.clear()
            report.contacts.clear()
            report.visible.clear()
        report.files += plots(doc, tmp, width, height)
        with open(os.path.join(tmp, "index.html"), "w", encoding="utf-8") as fh:
            fh.write(index_html(doc, report))
        report.files.append("index.html")
        publish(tmp, out_dir, report.files)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return report


def remove_stale(parent: str) -> None:
    """Delete the temporary report directories in `parent` left by graspkit processes that died
    (killed while building a report); their names carry the process id."""
    import re

    try:
        names = os.listdir(parent)
    except OSError:
        return
    for name in names:
        match = re.fullmatch(r"\.graspkit-report-(\d+)-.+", name)
        if match is None:
            continue
        try:
            os.kill(int(match.group(1)), 0)
            continue  # still running: not ours to remove
        except ProcessLookupError:
            shutil.rmtree(os.path.join(parent, name), ignore_errors=True)
        except (PermissionError, OverflowError):
            continue


def check_out_dir(out_dir: str) -> None:
    """Fail before any work if the report directory cannot be made or written."""
    parent = os.path.dirname(os.path.abspath(out_dir))
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise GraspkitError(out_dir, "exists and is not a directory")
    if not os.path.isdir(parent):
        raise GraspkitError(out_dir, "parent directory does not exist")
    target = out_dir if os.path.isdir(out_dir) else parent
    if not os.access(target, os.W_OK):
        raise GraspkitError(out_dir, "directory is not writable")
    if not out_dir or len(os.path.basename(os.path.abspath(out_dir))) > 200:
        raise GraspkitError(out_dir or "--report", "empty or too long a directory name")
    try:  # the report is built in a temporary directory beside it: prove that works now
        os.rmdir(tempfile.mkdtemp(prefix=".graspkit-probe-", dir=parent))
    except OSError as exc:
        raise GraspkitError(out_dir, f"cannot write beside it in {parent}: {exc.strerror}") from None


def publish(tmp: str, out_dir: str, files: list[str]) -> None:
    """Put the finished report in place whole: a new directory is renamed into place; an existing
    one is swapped with it in one atomic exchange (Linux renameat2; else two renames), then the
    files of the old directory that are not part of the report are moved back and the rest goes.
    A kill at any moment leaves either the old report or the new one at `out_dir`, never a mix."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it private; a report directory is not
    if not os.path.exists(out_dir):
        os.replace(tmp, out_dir)
        os.makedirs(tmp, exist_ok=True)  # so the caller's cleanup has something to remove
        return
    if not _exchange(tmp, out_dir):
        aside = tempfile.mkdtemp(prefix=".graspkit-old-", dir=os.path.dirname(os.path.abspath(out_dir)))
        os.rmdir(aside)
        os.rename(out_dir, aside)
        os.rename(tmp, out_dir)
        os.rename(aside, tmp)
    ours = set(files)
    for name in os.listdir(tmp):  # `tmp` now holds the old directory: keep what is not the report's
        if name not in ours and not os.path.exists(os.path.join(out_dir, name)):
            os.replace(os.path.join(tmp, name), os.path.join(out_dir, name))


def _exchange(a: str, b: str) -> bool:
    """Atomically swap two paths (renameat2 with RENAME_EXCHANGE); False where unsupported."""
    import ctypes
    import sys

    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    return renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0
