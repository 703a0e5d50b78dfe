"""`graspkit view` of a certified result (`graspkit certify`): the panel's Certificate section shows
the document's bound, best and gap, in the view logic and in the real window under Xvfb; hidden
for a result without a certificate."""

from __future__ import annotations

import copy
import json
import shutil
import subprocess
import sys
import textwrap
from dataclasses import replace

import pytest

import graspkit
from graspkit import shapes
from graspkit.errors import GraspkitError
from graspkit.viewer.session import Session
from graspkit.viewer.state import Viewer, certificate_text, panel_text

XVFB = shutil.which("xvfb-run")
CERT_KEYS = ("cert_bound", "cert_gap", "cert_search", "cert_seed", "cert_note")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A certified result (the 80-face bean, 3 levels, r = 0.3, proven optimal) and a plain run's."""
    d = tmp_path_factory.mktemp("certview")
    mesh = d / "bean1.off"
    shapes.write_off(str(mesh), *shapes.bean(1))
    kw = {"reach": 0.3, "levels": 2, "top_faces": 20, "fingertip": False, "cache": False}
    graspkit.certify(str(mesh), gap=0.0, **kw).to_json(str(d / "cert.json"))
    graspkit.synthesize(str(mesh), **kw).to_json(str(d / "plain.json"))
    return d / "cert.json", d / "plain.json"


def expected(cert: dict) -> dict[str, str]:
    """The section's lines, written out from the certificate's fields."""
    ratio = cert["seed_best"] / cert["upper_bound"]
    return {
        "cert_bound": f"bound {cert['upper_bound']:.4f}  best {cert['best']:.4f}",
        "cert_gap": f"gap {100 * cert['gap']:.2f}%  proven optimal",
        "cert_search": f"{cert['nodes']} nodes, {cert['open_nodes']} open, {cert['seconds']:.1f} s",
        "cert_seed": f"default run {cert['seed_best']:.4f}  (default / bound {ratio:.3f})",
        "cert_note": "",
    }


def test_panel_shows_the_certificate(files):
    cert_json, plain_json = files
    cert = json.loads(cert_json.read_text())["certificate"]
    assert cert["exhausted"]
    viewer = Viewer(Session.open(str(cert_json)))
    text = panel_text(viewer)
    assert {k: text[k] for k in CERT_KEYS} == expected(cert)
    plain = panel_text(Viewer(Session.open(str(plain_json))))
    assert all(plain[k] == "" for k in CERT_KEYS)


def test_changed_settings_say_what_the_bound_holds_for(files):
    viewer = Viewer(Session.open(str(files[0])))
    s = viewer.session.settings
    viewer.session.settings = replace(s, seed=s.seed + 5, restarts=3)  # only the seed run: still the bound
    assert certificate_text(viewer)["cert_note"] == ""
    viewer.session.settings = replace(s, reach=0.5, mu=0.5)
    assert certificate_text(viewer)["cert_note"] == "settings changed: the bound holds for mu 1.0, reach 0.3"
    opened = Viewer(Session.open(str(files[0]), overrides={"contacts": 4}))  # `graspkit view cert.json -m 4`
    assert certificate_text(opened)["cert_note"] == "settings changed: the bound holds for contacts 3"


def test_a_new_search_drops_the_certificate(files):
    viewer = Viewer(Session.open(str(files[0])))
    viewer.load_document(json.loads(files[1].read_text()))
    assert viewer.certificate is None and all(certificate_text(viewer)[k] == "" for k in CERT_KEYS)


def test_the_branch_and_bound_run_shows_its_grasp(files, tmp_path):
    """certify puts the branch and bound's grasp first when it beats the search; that run has no
    search path, and the viewer shows its grasp on level 0 (found from its contacts)."""
    doc = json.loads(files[0].read_text())
    bb = copy.deepcopy(doc["runs"][0])
    want = next(r["end_faces"] for r in bb["levels"] if r["level"] == 0)  # the same grasp, by the record
    bb["levels"] = []
    doc["runs"] = [bb, *doc["runs"]]
    path = tmp_path / "bb.json"
    path.write_text(json.dumps(doc))
    viewer = Viewer(Session.open(str(path)))
    assert viewer.step is None and viewer.faces.tolist() == want
    assert panel_text(viewer)["q"] == f"Q {bb['grasp']['quality']:.4f}"
    viewer.set_level(1)
    assert viewer.faces is None  # no search path above level 0
    viewer.set_run(1)
    viewer.set_level(0)
    assert viewer.faces.tolist() == want and viewer.step is not None  # the searched run, with its path


def test_a_malformed_certificate_is_refused(files, tmp_path):
    doc = json.loads(files[0].read_text())
    doc["certificate"]["gap"] = "small"
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(GraspkitError, match="certificate.gap: expected a finite number"):
        Session.open(str(path))


DRIVER = textwrap.dedent(
    """
    import json, sys, traceback
    from graspkit.viewer.session import Session
    from graspkit.viewer.state import Viewer
    from graspkit.viewer.window import open_window

    result, out = sys.argv[1], sys.argv[2]
    obs = {}
    viewer = Viewer(Session.open(result))
    win = open_window(viewer, 1100, 760, "certificate")

    def shown():
        return {"texts": win.texts(), "visible": win.cert_section.visible,
                "frames": {k: [w.frame.x, w.frame.y, w.frame.width, w.frame.height] for k, w in win.labels.items()}}

    def script():
        try:
            yield 5
            obs["loaded"] = shown()
            win.set_settings(mu=0.5)
            yield 2
            obs["changed"] = shown()
            win.set_settings(mu=1.0)
            assert win.start_search()
            yield lambda: win.job is None
            yield 3
            obs["searched"] = shown()
        except Exception:
            obs["error"] = traceback.format_exc()
        with open(out, "w") as fh:
            json.dump(obs, fh)
        win.quit()

    win.drive(script())
    win.app.run()
    """
)


@pytest.mark.slow
@pytest.mark.skipif(XVFB is None, reason="xvfb-run is not installed (apt-get install xvfb)")
def test_window_shows_the_certificate(files, tmp_path):
    script, out = tmp_path / "driver.py", tmp_path / "obs.json"
    script.write_text(DRIVER)
    proc = subprocess.run([XVFB, "-a", "-s", "-screen 0 1600x1000x24", sys.executable, str(script), str(files[0]),
                           str(out)], capture_output=True, text=True, timeout=200)  # fmt: skip
    assert out.exists(), f"the window driver wrote nothing (exit {proc.returncode}): {proc.stderr[-2000:]}"
    obs = json.loads(out.read_text())
    assert "error" not in obs, obs["error"]
    cert = json.loads(files[0].read_text())["certificate"]
    loaded = obs["loaded"]
    assert loaded["visible"] is True
    assert {k: loaded["texts"][k] for k in CERT_KEYS} == expected(cert)
    for key in ("cert_bound", "cert_gap", "cert_search", "cert_seed"):  # laid out: on screen, one under the other
        x, y, w, h = loaded["frames"][key]
        assert w > 0 and h > 0, (key, loaded["frames"][key])
    ys = [loaded["frames"][k][1] for k in ("cert_bound", "cert_gap", "cert_search", "cert_seed")]
    assert ys == sorted(ys) and len(set(ys)) == 4
    assert loaded["frames"]["faces"][1] < ys[0]  # below the grasp's lines
    assert obs["changed"]["texts"]["cert_note"] == "settings changed: the bound holds for mu 1.0"
    searched = obs["searched"]
    assert searched["texts"]["message"].startswith("search: ")
    assert searched["visible"] is False and all(searched["texts"][k] == "" for k in CERT_KEYS)
