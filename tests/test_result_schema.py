"""Result documents read back: the published `graspkit.result/1` schema accepts what graspkit writes
and every damaged or crafted document is one GraspkitError naming the file, the field and the
reason (never a KeyError, RecursionError, ValueError or a silently accepted NaN)."""

from __future__ import annotations

import copy
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest
from conftest import cli_in_process
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from graspkit import result
from graspkit.errors import GraspkitError
from graspkit.result import Result, read_document
from graspkit.shapes import bean, write_off

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> dict[str, Path]:
    """Real documents of `run` (with the fingertip check), `sample` and `close` on a small bean."""
    d = tmp_path_factory.mktemp("docs")
    mesh = d / "bean.off"
    write_off(str(mesh), *bean(1))
    small = ["--levels", "1", "--top-faces", "60"]
    commands = {
        "run": ["run", str(mesh), *small, "--workers", "1", "--restarts", "2"],
        "sample": ["sample", str(mesh), "--samples", "200"],
        "close": ["close", str(mesh), *small, "--restarts", "2"],
    }
    out = {}
    for name, args in commands.items():
        out[name] = d / f"{name}.json"
        proc = cli_in_process(*args, "--json", str(out[name]), "-q")
        assert proc.returncode == 0, proc.stderr
    return out


@pytest.fixture(scope="module")
def doc(written) -> dict:
    return json.loads(written["run"].read_text())


def refused(tmp_path: Path, text: str | bytes, *needles: str) -> str:
    """Write `text`, read it back: a one-line GraspkitError naming the file and every needle."""
    path = tmp_path / "bad.json"
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    with pytest.raises(GraspkitError) as info:
        read_document(path)
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg, msg
    for needle in needles:
        assert needle in msg, msg
    return msg


def test_the_schema_is_valid_published_and_accepts_what_graspkit_writes(written):
    shipped = json.loads((REPO / "graspkit" / "schema" / "result-1.json").read_text())
    assert json.loads((REPO / "docs" / "schema" / "result-1.json").read_text()) == shipped
    assert result.schema() == shipped  # read through importlib.resources
    jsonschema.Draft202012Validator.check_schema(shipped)
    for path in written.values():
        got = read_document(path)
        assert got == json.loads(path.read_text())
        res = Result.from_json(path)
        assert len(res.grasp.faces) == res.params["contacts"] and res.runs


@pytest.mark.parametrize(
    ("edit", "needles"),
    [
        (lambda d: d.pop("grasp"), ["'grasp' is a required property"]),
        (lambda d: d["grasp"].pop("faces"), ["grasp", "'faces' is a required property"]),
        (lambda d: d["runs"][0]["grasp"].pop("points"), ["runs[0].grasp", "'points'"]),
        (lambda d: d["grasp"].pop("normals"), ["grasp", "'normals'"]),
        (lambda d: d["params"].__setitem__("levels", "abc"), ["params.levels", "'abc' is not of type 'integer'"]),
        (lambda d: d["params"].__setitem__("contacts", 0), ["params.contacts", "0 is less than the minimum of 2"]),
        (lambda d: d["params"].__setitem__("contacts", 4), ["grasp.faces: 3 entries for 4 contacts"]),
        (lambda d: d["grasp"]["normals"][1].__setitem__(0, 5.0), ["grasp.normals[1]", "not a unit normal"]),
        (lambda d: d["runs"][0]["levels"][0]["path"][0].__setitem__(0, 10**6), ["runs[0].levels[0].path[0]"]),
        (lambda d: d["runs"][0]["levels"][0].__setitem__("level", 7), ["runs[0].levels[0].level: 7"]),
        (lambda d: d.__setitem__("runs", []), ["runs", "should be non-empty"]),
        (lambda d: d.__setitem__("schema", "graspkit.result/9"), ["graspkit.result/9"]),
    ],
)
def test_damaged_documents_name_the_field(tmp_path, doc, edit, needles):
    bad = copy.deepcopy(doc)
    edit(bad)
    refused(tmp_path, json.dumps(bad), *needles)


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ('"mu": 1.0', '"mu": NaN', "NaN is not a number JSON allows"),
        ('"reach": 0.5', '"reach": Infinity', "Infinity is not a number JSON allows"),
        ('"reach": 0.5', '"reach": 1e999', "1e999 is out of range"),
        ('"seed": 0', '"seed": ' + "9" * 5000, "an integer with 5000 digits"),
    ],
)
def test_numbers_json_or_a_double_cannot_hold_are_refused(tmp_path, doc, old, new, needle):
    text = json.dumps(doc)
    assert old in text
    refused(tmp_path, text.replace(old, new, 1), needle)


def test_non_finite_quality_is_refused_even_when_parsed_leniently(doc):
    bad = copy.deepcopy(doc)
    bad["grasp"]["quality"] = -math.inf
    with pytest.raises(GraspkitError, match=r"grasp\.quality: -inf is not a finite number"):
        result.validate(bad, "doc")


def test_deep_nesting_big_files_and_special_files(tmp_path, monkeypatch):
    refused(tmp_path, "[" * 100_000 + "]" * 100_000, "nests 100000 levels")
    refused(tmp_path, '{"a": "' + "[" * 5000 + '"}', "not a graspkit result")  # brackets in a string do not nest
    refused(tmp_path, b"\xff\xfe{}", "not UTF-8")
    refused(tmp_path, "{", "not valid JSON")
    refused(tmp_path, "[]", "no 'schema'")
    monkeypatch.setattr(result, "MAX_BYTES", 10)
    refused(tmp_path, "{" + " " * 20 + "}", "a result is at most 10")
    monkeypatch.undo()
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    with pytest.raises(GraspkitError, match="not a regular file"):
        read_document(fifo)  # would block forever if it were opened
    with pytest.raises(GraspkitError, match="is a directory"):
        read_document(tmp_path)
    link = tmp_path / "zero.json"
    link.symlink_to("/dev/zero")
    with pytest.raises(GraspkitError, match="not a regular file"):
        read_document(link)


def test_report_of_a_damaged_result_is_a_one_line_error(tmp_path, doc):
    bad = copy.deepcopy(doc)
    del bad["runs"][0]["grasp"]["normals"]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    proc = subprocess.run([sys.executable, "-m", "graspkit", "report", str(path), "--out", str(tmp_path / "rep")],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f"graspkit: error: {path}: runs[0].grasp: 'normals' is a required property"
    ]
    assert not (tmp_path / "rep").exists()


# ---------------------------------------------------------------- mutated documents

JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True) | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=6,
)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


def _use(res: Result) -> None:
    """What a reader does with a document: every typed accessor."""
    g = res.grasp
    assert g.points.shape == (len(g.faces), 3)
    for r in res.runs:
        assert r.grasp.normals.shape == (len(r.grasp.faces), 3)
    res.settings.check()


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_any_mutation_is_accepted_whole_or_refused_in_one_line(tmp_path, doc, data):
    bad = copy.deepcopy(doc)
    paths = [p for p in _paths(bad) if p]
    where = data.draw(st.sampled_from(paths))
    parent = bad
    for key in where[:-1]:
        parent = parent[key]
    if data.draw(st.booleans()):
        parent[where[-1]] = data.draw(JSON_VALUES)
    elif isinstance(parent, dict):
        del parent[where[-1]]
    else:
        parent.pop(where[-1])
    path = tmp_path / "mutated.json"
    path.write_text(json.dumps(bad))
    try:
        res = Result.from_json(path)
    except GraspkitError as exc:
        assert "\n" not in str(exc) and str(path) in str(exc)
        return
    try:
        _use(res)
    except GraspkitError:
        pass  # accepted by the reader, refused by Settings.check (e.g. an unknown objective)


def test_the_viewer_reads_through_the_same_reader(tmp_path, doc):
    from graspkit.viewer.session import Session

    bad = copy.deepcopy(doc)
    bad["params"]["mu"] = -1.0
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    with pytest.raises(GraspkitError, match=r"bad\.json: params\.mu: -1\.0 is less than the minimum of 0"):
        Session.open_result(str(path))
