"""The report of a certified result (`graspkit certify`): a Certificate section with the document's
numbers, a certificate line on the grasp images, none of it for a result without a certificate."""

from __future__ import annotations

import copy
import importlib.util
import json
import os
import subprocess
import sys
from html.parser import HTMLParser

import numpy as np
import pytest

import graspkit
from graspkit import report, shapes
from graspkit.errors import GraspkitError
from graspkit.report import certificate as rc
from graspkit.report.document import Report

W, H = 200, 160
HAS_VTK = importlib.util.find_spec("vtk") is not None
needs_osmesa = pytest.mark.skipif(not HAS_VTK, reason="VTK is not installed: pip install 'graspkit[osmesa]'")


class Cells(HTMLParser):
    """index.html's certificate rows: id -> (header, cell text, data-value), and every h2 heading."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: dict[str, list] = {}
        self.headings: list[str] = []
        self._row: str | None = None
        self._into: str | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "tr" and (a.get("id") or "").startswith("cert-"):
            self._row = a["id"].removeprefix("cert-")
            self.rows[self._row] = ["", "", None]
        elif tag == "th" and self._row:
            self._into = "th"
        elif tag == "td" and self._row:
            self._into = "td"
            self.rows[self._row][2] = a.get("data-value")
        elif tag == "h2":
            self._into = "h2"
            self.headings.append("")

    def handle_endtag(self, tag):
        if tag == "tr":
            self._row = None
        if tag in ("th", "td", "h2"):
            self._into = None

    def handle_data(self, data):
        if self._into == "h2":
            self.headings[-1] += data
        elif self._into and self._row:
            self.rows[self._row][0 if self._into == "th" else 1] += data


def parsed(path) -> Cells:
    p = Cells()
    p.feed(open(path, encoding="utf-8").read())
    return p


@pytest.fixture(scope="module")
def bean_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("mesh") / "bean1.off"
    shapes.write_off(str(path), *shapes.bean(1))
    return path


@pytest.fixture(scope="module")
def proven(bean_file):
    """A real certify run proven optimal: the 80-face bean, 3 levels, r = 0.3, gap 0 (about 1 s)."""
    return graspkit.certify(str(bean_file), reach=0.3, levels=2, top_faces=20, fingertip=False, cache=False, gap=0.0)


@pytest.fixture(scope="module")
def unproven():
    """A real certify run cut short: the 320-face bean, r = 0.33, 1 s of branch and bound."""
    return graspkit.certify(shapes.bean(2), reach=0.33, fingertip=False, cache=False, gap=0.01, time_budget=1)


def check_rows(rows: dict[str, list], cert: dict) -> None:
    """Every number and word of the section against the certificate it came from."""
    for key, field in (("best-grasp-met", "best"), ("proven-upper-bound", "upper_bound"),
                       ("seed-default-run", "seed_best"), ("gap", "gap")):  # fmt: skip
        assert float(rows[key][2]) == cert[field], key  # exact, through the data-value
    assert rows["best-grasp-met"][1] == f"{cert['best']:.4f}"
    assert rows["proven-upper-bound"][1] == f"{cert['upper_bound']:.4f}"
    assert rows["seed-default-run"][1] == f"{cert['seed_best']:.4f}"
    assert rows["gap"][1].startswith(f"{100 * cert['gap']:.2f}%")
    ratio = cert["seed_best"] / cert["upper_bound"]  # the proven fraction of the optimum
    assert float(rows["default-run-over-bound"][2]) == pytest.approx(ratio, rel=1e-12)
    assert rows["default-run-over-bound"][0] == "default run / bound"
    assert rows["default-run-over-bound"][1].startswith(
        f"{ratio:.4f} (the default run reaches at least {100 * ratio:.1f}%"
    )
    search = rows["search"][1]
    for n in (cert["nodes"], cert["open_nodes"], cert["leaves"]):
        assert str(n) in search
    assert f"{cert['seconds']:.1f} s" in search
    assert rows["objective-bounded"][1] == f"{cert['objective']}: {cert['bounded']}"
    assert rows["grasp-space"][1] == cert["grasp_space"]
    assert all(r in rows["relaxations"][1] for r in cert["relaxations"])


@needs_osmesa
def test_report_of_a_proven_result_has_the_certificate(proven, tmp_path):
    cert = proven.doc["certificate"]
    assert cert["exhausted"] and cert["proven_optimal"]
    rep = proven.report(tmp_path / "rep", "osmesa", W, H)
    assert rep.renderer == "osmesa", rep.missing
    page = parsed(tmp_path / "rep" / "index.html")
    assert "Certificate" in page.headings
    check_rows(page.rows, cert)
    assert page.rows["verdict"][1] == "proven optimal (every node was closed)"
    assert cert["best"] == pytest.approx(proven.doc["grasp"]["quality"], abs=1e-8)


def test_unproven_certificate_says_why_it_stopped(unproven, tmp_path):
    cert = unproven.doc["certificate"]
    assert not cert["proven_optimal"] and cert["stopped"] == "time budget" and cert["gap"] > 0.01
    rows = {r.label: r for r in rc.rows(cert)}
    assert rows["verdict"].text == "NOT proven (the time budget ran out)"
    assert rows["default run / bound"].number == pytest.approx(cert["seed_best"] / cert["upper_bound"], rel=1e-12)
    assert rows["default run / bound"].number < 1.0
    assert rc.summary(cert) == (f"certificate: best {cert['best']:.4f}  bound {cert['upper_bound']:.4f}  "
                                f"gap {100 * cert['gap']:.2f}%  NOT proven")  # fmt: skip


@needs_osmesa
def test_report_of_an_unproven_result(unproven, tmp_path):
    rep = unproven.report(tmp_path / "rep", "osmesa", W, H)
    assert rep.renderer == "osmesa", rep.missing
    page = parsed(tmp_path / "rep" / "index.html")
    check_rows(page.rows, unproven.doc["certificate"])
    assert page.rows["verdict"][1] == "NOT proven (the time budget ran out)"


def test_grasp_images_carry_the_certificate_line(proven, tmp_path):
    doc, h = proven.doc, proven.hierarchy
    jobs = report.build_jobs(doc, h, W, H, Report(str(tmp_path)))
    line = rc.summary(doc["certificate"])
    c = doc["certificate"]
    assert line == f"certificate: best {c['best']:.4f}  bound {c['upper_bound']:.4f}  gap 0.00%  proven"
    for name in ("grasp_1.png", "grasp_2.png", "grasp_3.png"):
        assert jobs[name][2][-1] == line
    plain = {k: v for k, v in doc.items() if k != "certificate"}
    jobs = report.build_jobs(plain, h, W, H, Report(str(tmp_path)))
    assert not any("certificate" in text for job in jobs.values() for text in job[2])


@needs_osmesa
def test_a_result_without_certificate_has_no_section(bean_file, tmp_path):
    res = graspkit.synthesize(str(bean_file), reach=0.3, levels=2, top_faces=20, fingertip=False, cache=False)
    assert "certificate" not in res.doc
    res.report(tmp_path / "rep", "osmesa", W, H)
    page = parsed(tmp_path / "rep" / "index.html")
    assert "Certificate" not in page.headings and not page.rows
    assert "Best grasp" in page.headings  # the page itself is there


@needs_osmesa
def test_a_branch_and_bound_grasp_without_search_path(proven, tmp_path):
    """certify puts the branch and bound's grasp first when it beats the seed runs; that run has no
    level records. Its faces are found from its contacts, the path images show the searched run."""
    doc = copy.deepcopy(proven.doc)
    searched = doc["runs"][0]
    h = proven.hierarchy
    want = report.final_faces(searched)
    bb = copy.deepcopy(searched)
    bb["levels"] = []
    assert report.final_faces(bb, h).tolist() == want.tolist()
    with pytest.raises(GraspkitError, match="needs the hierarchy"):
        report.final_faces(bb)
    moved = copy.deepcopy(bb)
    moved["grasp"]["points"][0][0] += 1e-3
    with pytest.raises(GraspkitError, match="not on the mesh"):
        report.final_faces(moved, h)
    doc["runs"] = [bb, *doc["runs"]]
    assert report.searched_run(doc) is doc["runs"][1]
    rep = report.write(doc, h, str(tmp_path / "rep"), "osmesa", W, H)
    assert "path_1.png" in rep.files and "grasp_1.png" in rep.files
    assert np.allclose(rep.contacts["grasp_1.png"], h.levels[0].midpoints[want])
    jobs = report.build_jobs(doc, h, W, H, Report(str(tmp_path)))
    assert jobs["path_1.png"][2][-1].startswith("of the best searched run")
    assert "Certificate" in parsed(tmp_path / "rep" / "index.html").headings
    assert "objective.png" in rep.files and "steps.png" in rep.files  # the plots show the searched runs


def test_no_grasp_can_count(tmp_path):
    """r = 0.2 on the 80-face bean: no reachable grasp is force-closed, the bound is null."""
    res = graspkit.certify(shapes.bean(1), reach=0.2, levels=2, top_faces=20, fingertip=False, cache=False, gap=0.0,
                           time_budget=30)  # fmt: skip
    cert = res.doc["certificate"]
    assert cert["upper_bound"] is None and cert["best"] is None
    rows = {r.label: r for r in rc.rows(cert)}
    assert rows["proven upper bound"].text == "none (no grasp of the space can count)"
    assert rows["verdict"].text.startswith("proven: no grasp of the space can count")
    assert rows["default run / bound"].number is None and rows["default run / bound"].text.startswith("-")
    assert rc.summary(cert).startswith("certificate: best none  bound none")


def cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "graspkit", *args], capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "PYTHONPATH": os.getcwd()})  # fmt: skip


@pytest.mark.slow
@needs_osmesa
def test_cli_certify_writes_the_report(bean_file, tmp_path):
    out, js = tmp_path / "rep", tmp_path / "c.json"
    proc = cli("certify", str(bean_file), "--reach", "0.3", "--levels", "2", "--top-faces", "20", "--no-collision",
               "--gap", "0", "--json", str(js), "--report", str(out), "--renderer", "osmesa", "--width", "200",
               "--height", "160")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "with the osmesa renderer" in proc.stderr and f"wrote 12 files to {out}" in proc.stderr
    cert = json.loads(js.read_text())["certificate"]
    check_rows(parsed(out / "index.html").rows, cert)
    # graspkit report on the saved certified result gives the same section
    again = tmp_path / "again"
    proc = cli("report", str(js), "--out", str(again), "--renderer", "osmesa", "--width", "200", "--height", "160")
    assert proc.returncode == 0, proc.stderr
    assert parsed(again / "index.html").rows == parsed(out / "index.html").rows


def test_cli_certify_report_bad_input_is_one_line(bean_file, tmp_path):
    same = tmp_path / "x"
    for args, needle in (
        (["--json", str(same), "--report", str(same)], "--json and --report name the same path"),
        (["--report", str(tmp_path / "no" / "dir")], "parent directory does not exist"),
        (["--report", str(tmp_path / "r"), "--renderer", "nope"], "unknown renderer 'nope'"),
    ):
        proc = cli("certify", str(bean_file), "--no-collision", *args, timeout=120)
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1 and needle in lines[0], proc.stderr
        assert not same.exists() and not (tmp_path / "r").exists()


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"best": "high"}, "certificate.best: expected a finite number or null"),
        ({"upper_bound": float("nan")}, "certificate.upper_bound: expected a finite number or null"),
        ({"nodes": -1}, "certificate.nodes: expected an integer >= 0"),
        ({"leaves": 2.5}, "certificate.leaves: expected an integer >= 0"),
        ({"proven_optimal": "yes"}, "certificate.proven_optimal: expected true or false"),
        ({"relaxations": "none"}, "certificate.relaxations: expected a list of strings"),
        ({"stopped": 3}, "certificate.stopped: expected a string"),
        (None, "certificate.gap: missing"),
    ],
)
def test_a_malformed_certificate_is_refused(proven, tmp_path, change, needle):
    doc = copy.deepcopy(proven.doc)
    if change is None:
        del doc["certificate"]["gap"]
    else:
        doc["certificate"].update(change)
    with pytest.raises(GraspkitError, match=needle) as err:
        rc.certificate_of(doc, "r.json")
    assert str(err.value).startswith("r.json: ")
    with pytest.raises(GraspkitError, match=needle):  # before any work: nothing written
        report.write(doc, proven.hierarchy, str(tmp_path / "rep"), "osmesa", W, H)
    assert os.listdir(tmp_path) == []
    assert rc.certificate_of({k: v for k, v in doc.items() if k != "certificate"}) is None


def test_cli_report_of_a_malformed_certificate_is_one_line(proven, tmp_path):
    doc = copy.deepcopy(proven.doc)
    doc["certificate"]["best"] = "high"
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    out = tmp_path / "rep"
    proc = cli("report", str(path), "--out", str(out), timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0] == f"graspkit: error: {path}: certificate.best: expected a finite number or null, got 'high'"
    assert not out.exists()
