"""Writing a report whole or not at all: built in a temporary directory, then swapped into place.

The report directory may be new, empty (it is kept and filled) or a previous report (swapped
whole); one holding anything graspkit did not write is refused before any work, and a link is
followed to its directory, never replaced (`graspkit.files`).
"""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Callable
from typing import Any

from graspkit import files
from graspkit import render as rd
from graspkit.errors import GraspkitError
from graspkit.hierarchy import Hierarchy
from graspkit.report.certificate import certificate_of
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
    real = check_out_dir(out_dir)
    certificate_of(doc)  # a malformed certificate is an error before any work
    if renderer != "auto" and renderer not in rd.available():
        raise GraspkitError("renderer", f"unknown renderer {renderer!r}; available: auto, {', '.join(rd.available())}")
    parent = os.path.dirname(os.path.abspath(real))
    remove_stale(parent)
    tmp = ""
    try:
        tmp = tempfile.mkdtemp(prefix=f".graspkit-report-{os.getpid()}-", dir=parent)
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
        if tmp:
            files.remove_owned(tmp, owned)
    return report


#: the names a report's files have (`figures.build_jobs`, `plots.plots`, `html.index_html`)
_NAMES = re.compile(r"(grasp|path|landscape)_\d+\.png|(hierarchy|objective|evaluations|steps)\.png|index\.html")
#: what index.html of a graspkit report starts with (html.index_html)
_PAGE = b"<title>graspkit report:"


def owned(path: str) -> bool:
    """Whether `path` in a report directory is a file a graspkit report writes: a report's PNG, or
    its index.html (which must be graspkit's page), or a temporary file of graspkit's."""
    name = os.path.basename(path)
    if os.path.islink(path) or not os.path.isfile(path):
        return False
    if name.startswith(files.TEMP_PREFIX):
        return True
    if _NAMES.fullmatch(name) is None:
        return False
    if name != "index.html":
        return True
    try:
        with open(path, "rb") as fh:
            return _PAGE in fh.read(4096)
    except OSError:
        return False


def remove_stale(parent: str) -> None:
    """Delete the temporary report directories in `parent` left by graspkit processes that died
    (killed while building a report); their names carry the process id. Only a report's own
    files are deleted: a directory holding anything else stays."""
    try:
        names = os.listdir(parent)
    except OSError:
        return
    for name in names:
        match = re.fullmatch(r"\.graspkit-report-(\d+)-.+", name)
        if match is None or os.path.islink(os.path.join(parent, name)):
            continue
        try:
            os.kill(int(match.group(1)), 0)
            continue  # still running: not ours to remove
        except ProcessLookupError:
            files.remove_owned(os.path.join(parent, name), owned)
        except (PermissionError, OverflowError):
            continue


def check_out_dir(out_dir: str) -> str:
    """Fail before any work if the report directory cannot be made or written, or holds files
    graspkit did not write; the real directory (a link followed) the report goes to."""
    if not out_dir or len(os.path.basename(os.path.abspath(out_dir))) > 200:
        raise GraspkitError(out_dir or "--report", "empty or too long a directory name")
    return files.check_output_dir(out_dir, "--report", owned)


def publish(tmp: str, out_dir: str, names: list[str]) -> None:
    """Put the finished report in `tmp` in place at `out_dir` whole (`files.publish_dir`): a new
    directory is renamed into place, an empty one filled, a previous report swapped with it in one
    atomic exchange (its files are then left in `tmp` for the caller to remove). A directory that
    holds anything else is refused, and a kill at any moment leaves the old report or the new one
    at `out_dir`, never a mix. `names` are the report's files (all in `tmp`)."""
    missing = [n for n in names if not os.path.isfile(os.path.join(tmp, n))]
    if missing:
        raise GraspkitError(out_dir, f"report incomplete: {', '.join(missing)} not written")
    files.publish_dir(tmp, out_dir, owned)
