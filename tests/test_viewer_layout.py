"""The viewer's window as it first opens, under Xvfb: the panel's text laid out, nothing on stdout.

A driver opens the real window on a mesh (searched at once, as `graspkit view MESH` does) or a
saved result and, without any resize, records after the search every label's frame as shown,
then asks for one more layout pass only to measure the size each shown text needs (Open3D's own
`calc_preferred_size`); a second run of `graspkit view --screenshot` must print
nothing on stdout (Filament's start-up lines went there).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
BEAN = REPO / "meshes" / "bean.off"
XVFB = shutil.which("xvfb-run")
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(XVFB is None, reason="xvfb-run is not installed (apt-get install xvfb)"),
]

DRIVER = textwrap.dedent(
    """
    import json, sys
    from open3d.visualization import gui
    from graspkit.viewer.session import Session
    from graspkit.viewer.state import Viewer
    from graspkit.viewer.window import open_window

    target, out = sys.argv[1], sys.argv[2]
    viewer = Viewer(Session.open(target, levels=2, overrides={"fingertip": False}))
    win = open_window(viewer, 1100, 760, "layout")
    if not viewer.runs:
        win.start_search()  # as `graspkit view MESH` does: the panel's text arrives after the first layout
    wanted = {}
    own_layout = win._on_layout

    def on_layout(ctx):
        own_layout(ctx)
        for key, lab in win.labels.items():
            size = lab.calc_preferred_size(ctx, gui.Widget.Constraints())
            wanted[key] = [size.width, size.height]

    win.window.set_on_layout(on_layout)

    def script():
        yield lambda: win.job is None
        yield 8
        frames = {k: [l.frame.x, l.frame.y, l.frame.width, l.frame.height] for k, l in win.labels.items()}
        wanted.clear()
        win.window.set_needs_layout()  # only to measure what the shown texts need; frames are as they were shown
        win.window.post_redraw()
        yield lambda: len(wanted) == len(win.labels)
        json.dump({"frames": frames, "wanted": wanted, "texts": win.texts()}, open(out, "w"))
        win.quit()

    win.drive(script())
    win.app.run()
    """
)


@pytest.fixture(scope="module")
def result_json(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("layout") / "bean.json"
    subprocess.run([sys.executable, "-m", "graspkit", "run", str(BEAN), "--levels", "2", "--no-collision", "-q",
                    "--json", str(out)], check=True, capture_output=True, timeout=300)  # fmt: skip
    return out


def under_xvfb(*cmd: str) -> subprocess.CompletedProcess:
    assert XVFB is not None
    return subprocess.run([XVFB, "-a", "-s", "-screen 0 1600x1000x24", *cmd], capture_output=True, text=True,
                          timeout=240)  # fmt: skip


def overlap(a: list[int], b: list[int]) -> bool:
    return a[0] < b[0] + b[2] and b[0] < a[0] + a[2] and a[1] < b[1] + b[3] and b[1] < a[1] + a[3]


@pytest.mark.parametrize("target", ["mesh", "result"])
def test_panel_text_is_laid_out_at_first_show_without_overlaps(target, result_json, tmp_path):
    script, out = tmp_path / "driver.py", tmp_path / "layout.json"
    script.write_text(DRIVER)
    res = under_xvfb(sys.executable, str(script), str(BEAN if target == "mesh" else result_json), str(out))
    assert out.exists(), f"the driver wrote nothing (exit {res.returncode}): {res.stderr[-2000:]}"
    obs = json.loads(out.read_text())
    frames, wanted, texts = obs["frames"], obs["wanted"], obs["texts"]
    shown = [k for k in frames if texts.get(k)]
    assert {"q", "r", "force_closed", "reachable", "faces"} <= set(shown), texts
    for key in shown:
        w, h = wanted[key]
        assert frames[key][2] >= w, (
            f"label {key!r} ({texts[key]!r}) is {frames[key][2]} px wide but needs {w}: it wraps"
        )
        assert frames[key][3] >= h, f"label {key!r} is {frames[key][3]} px high but needs {h}"
    for i, a in enumerate(shown):
        for b in shown[i + 1 :]:
            assert not overlap(frames[a], frames[b]), f"labels {a!r} and {b!r} overlap: {frames[a]} {frames[b]}"


def test_opening_the_viewer_prints_nothing_on_stdout(result_json, tmp_path):
    shot = tmp_path / "view.png"
    res = under_xvfb(sys.executable, "-m", "graspkit", "view", str(result_json), "--screenshot", str(shot))
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout == "", res.stdout
    from PIL import Image

    img = np.asarray(Image.open(shot))
    assert img.ndim == 3 and img.shape[0] > 100 and img.std() > 5  # a picture, not a blank
