"""`graspkit view`: an interactive Open3D window on a mesh or a saved result.

`state` holds the view logic (what is shown for a state, the effect of moving a contact, the
path player) with no GUI code; `scene` turns a state into geometry and does the picking maths;
`window` maps both to Open3D's GUI widgets. `main` is what the command line calls.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys
from typing import Any

from graspkit.errors import GraspkitError

NO_DISPLAY_HINT = (
    "the viewer needs a window; for images without one use `graspkit run --report DIR` "
    "(or `graspkit report RESULT.json --out DIR`), or give it a virtual display: `xvfb-run -a graspkit view ...`"
)


def display_problem() -> str | None:
    """Why no window can be opened here (no $DISPLAY, or the X server does not answer), else None.

    Checked before Open3D starts, because Open3D aborts the process when it cannot open a window
    instead of raising. The probe uses libxcb, not Xlib: an Xlib call before the window system's
    own `XInitThreads` leaves Xlib thread-unsafe, and the renderer's thread then crashes.
    """
    if sys.platform in ("darwin", "win32"):
        return None
    display = os.environ.get("DISPLAY")
    if not display:
        return "no display ($DISPLAY is not set)"
    name = ctypes.util.find_library("xcb")
    if name is None:
        return None  # cannot check without libxcb; Open3D will say what is wrong
    try:
        xcb = ctypes.CDLL(name)
        xcb.xcb_connect.restype = ctypes.c_void_p
        xcb.xcb_connect.argtypes = [ctypes.c_char_p, ctypes.c_void_p]
        xcb.xcb_connection_has_error.argtypes = [ctypes.c_void_p]
        xcb.xcb_disconnect.argtypes = [ctypes.c_void_p]
        conn = xcb.xcb_connect(display.encode(), None)
        failed = xcb.xcb_connection_has_error(conn) != 0
        xcb.xcb_disconnect(conn)
    except (OSError, AttributeError):
        return None
    return f"no display (cannot connect to X display {display!r})" if failed else None


def check_screenshot(path: str) -> None:
    """Fail before any work when the screenshot cannot be written there."""
    directory = os.path.dirname(os.path.abspath(path))
    if not path.lower().endswith(".png"):
        raise GraspkitError(path, "the screenshot is written as PNG: give a path ending in .png")
    if not os.path.isdir(directory):
        raise GraspkitError(path, "output directory does not exist")
    if not os.access(directory, os.W_OK):
        raise GraspkitError(path, "output directory is not writable")


def main(
    target: str,
    overrides: dict[str, Any] | None = None,
    levels: int | None = None,
    top_faces: int | None = None,
    screenshot: str | None = None,
    width: int = 1280,
    height: int = 860,
) -> None:
    """Open the window on `target` (a mesh, searched at once, or a result JSON) until it is closed;
    with `screenshot`, render it once, save the PNG and return. GraspkitError for a bad file, a
    missing display or a screenshot that could not be written."""
    from graspkit.viewer.session import Session
    from graspkit.viewer.state import Viewer

    if screenshot is not None:
        check_screenshot(screenshot)
    problem = display_problem()
    if problem is not None:
        raise GraspkitError("view", f"{problem}: {NO_DISPLAY_HINT}")
    session = Session.open(target, levels=levels, top_faces=top_faces, overrides=overrides)
    viewer = Viewer(session)
    if session.settings.fingertip:
        session.feasibility()  # a fingertip that fits nowhere is an error before the window opens

    from graspkit.viewer.window import open_window, quiet_stdout

    with quiet_stdout():  # the viewer writes nothing on stdout; Filament's driver lines go nowhere
        win = open_window(viewer, width, height, f"graspkit view: {os.path.basename(target)}")
        if not viewer.runs:
            win.start_search()
        outcome: dict[str, str | None] = {}
        if screenshot is not None:

            def finished(reason: str | None) -> None:
                outcome["reason"] = reason
                win.quit()

            win.screenshot(screenshot, finished)
        win.app.run()
    if outcome.get("reason"):
        raise GraspkitError(str(screenshot), str(outcome["reason"]))
