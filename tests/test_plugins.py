"""The plugin registry: interfaces, options, listing, failure isolation, built-ins' conformance."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from graspkit import testing
from graspkit.errors import GraspkitError
from graspkit.plugin import Option, registry

GRASPKIT = [sys.executable, "-m", "graspkit"]

FAKE_MODULE = '''
"""A throw-away third-party plugin module."""
import numpy as np
from graspkit.plugin import Option


class Farthest:
    """Largest contact distance from the grasp centroid, times a scale."""

    description = "largest contact distance from the centroid (fake plugin)"
    options = (Option("scale", float, 1.0, "multiplier"),)

    def __init__(self, scale=1.0):
        self.scale = float(scale)

    def __call__(self, points):
        p = np.asarray(points, dtype=np.float64)
        return self.scale * np.linalg.norm(p - p.mean(axis=-2, keepdims=True), axis=-1).max(axis=-1)


class Raises:
    def __init__(self):
        raise RuntimeError("cannot find my licence file")


class NotCallable:
    """Instances have no __call__."""


class WrongArity:
    """A quality that forgot the centre of mass."""

    def __call__(self, points, normals):
        return np.zeros(len(points))


class FailsLater:
    """Loads fine, raises on its first evaluation (a bug in a plugin's numerics)."""

    def __call__(self, points, normals, center):
        raise FloatingPointError("division by zero in my metric")


class BadOptions:
    options = ("mu",)

    def __call__(self, points):
        return np.zeros(len(points))
'''

ENTRY_POINTS = """
[graspkit.reachability]
farthest = graspkit_fake_plugin:Farthest
bad-options = graspkit_fake_plugin:BadOptions

[graspkit.quality]
broken-import = graspkit_fake_missing_dependency:Metric
raises = graspkit_fake_plugin:Raises
not-callable = graspkit_fake_plugin:NotCallable
wrong-arity = graspkit_fake_plugin:WrongArity
fails-later = graspkit_fake_plugin:FailsLater
"""


@pytest.fixture
def fake_plugin(tmp_path, monkeypatch):
    """A distribution graspkit-fake 1.2.3 installed as a .dist-info on sys.path, for one test."""
    (tmp_path / "graspkit_fake_plugin.py").write_text(FAKE_MODULE)
    (tmp_path / "graspkit_fake_missing_dependency.py").write_text("import a_module_that_is_not_installed\n")
    info = tmp_path / "graspkit_fake-1.2.3.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: graspkit-fake\nVersion: 1.2.3\n")
    (info / "entry_points.txt").write_text(textwrap.dedent(ENTRY_POINTS))
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    for mod in ("graspkit_fake_plugin", "graspkit_fake_missing_dependency"):
        sys.modules.pop(mod, None)


def cli(*args: str, path: Path | None = None, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    if path is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(path), env.get("PYTHONPATH", "")])
    return subprocess.run([*GRASPKIT, *args], capture_output=True, text=True, env=env, cwd=cwd, timeout=120)


BUILTINS = {
    "quality": {"l1", "l1-signed"},
    "reachability": {"centroid", "span"},
    "neighborhood": {"ring", "adaptive"},
    "initializer": {"random", "kmeans"},
}


def test_builtins_come_from_graspkits_own_entry_points():
    for group, names in BUILTINS.items():
        found = registry.entries(group)
        assert names <= set(found)
        for name in names:
            assert found[name].distribution == "graspkit"
            assert found[name].problem is None
            assert found[name].description


@pytest.mark.parametrize(
    ("group", "name", "options"),
    [
        ("quality", "l1", {}),
        ("quality", "l1-signed", {}),
        ("reachability", "centroid", {}),
        ("reachability", "span", {}),
        ("neighborhood", "ring", {"eta": 2}),
        ("neighborhood", "adaptive", {}),
        ("initializer", "random", {}),
        ("initializer", "kmeans", {"samples": 16}),
    ],
)
def test_builtins_pass_the_conformance_checks(group, name, options):
    check = getattr(testing, f"check_{group}_plugin")
    check(registry.create(group, name, **options))


def test_conformance_checks_catch_broken_strategies():
    class OrderDependent:
        def __call__(self, points, normals, center):
            return np.asarray(points, dtype=np.float64)[:, 0, 0]

    class WrongShape:
        def __call__(self, points):
            return np.zeros((len(points), 1))

    class ForgetsOwnFace:
        def __call__(self, adjacency, grasp, force_closed):
            return [adjacency[int(f)].indices for f in grasp]

    class IgnoresAllowed:
        def __call__(self, level, contacts, rng, objective):
            return np.arange(contacts)[None]

    cases = [
        (testing.check_quality_plugin, OrderDependent(), "order of the contacts"),
        (testing.check_reachability_plugin, WrongShape(), "shape"),
        (testing.check_neighborhood_plugin, ForgetsOwnFace(), "own face"),
        (testing.check_initializer_plugin, IgnoresAllowed(), "allowed"),
    ]
    for check, obj, message in cases:
        with pytest.raises(testing.PluginCheckError, match=message):
            check(obj)


def test_a_third_party_plugin_is_listed_and_selectable(fake_plugin):
    entry = registry.entries("reachability")["farthest"]
    assert (entry.distribution, entry.version, entry.problem) == ("graspkit-fake", "1.2.3", None)
    assert entry.options == (Option("scale", float, 1.0, "multiplier"),)
    lines = "\n".join(registry.listing(verbose=True))
    assert "farthest" in lines and "graspkit-fake 1.2.3" in lines and "largest contact distance" in lines
    assert "--opt reachability.scale (float, default 1.0): multiplier" in lines
    model = registry.create("reachability", "farthest", scale="2")  # CLI strings are parsed by type
    pts = np.array([[[1.0, 0, 0], [-1.0, 0, 0], [0, 0, 0]]])
    assert model(pts)[0] == pytest.approx(2.0)
    testing.check_reachability_plugin(model)


def test_broken_plugins_are_reported_by_name_and_package_and_the_rest_works(fake_plugin):
    problems = {e.name: e.problem for e in registry.broken()}
    assert "a_module_that_is_not_installed" in problems["broken-import"]
    assert "cannot find my licence file" in problems["raises"]
    assert "not callable" in problems["not-callable"]
    assert "3 positional arguments" in problems["wrong-arity"]
    assert "Option" in problems["bad-options"]
    assert "farthest" not in problems and "l1" not in problems
    for name in ("broken-import", "raises", "not-callable", "wrong-arity"):
        with pytest.raises(GraspkitError, match=f"quality '{name}' from graspkit-fake 1.2.3"):
            registry.create("quality", name)
    assert registry.create("quality", "l1") is not None
    listing = "\n".join(registry.listing())
    assert listing.count("BROKEN") == 5 and "l1-signed" in listing


def test_unknown_names_and_bad_options_list_what_is_valid():
    with pytest.raises(GraspkitError, match=r"^init: unknown initializer 'nope'; available: kmeans, random"):
        registry.create("initializer", "nope")
    with pytest.raises(GraspkitError, match=r"has no option 'eta'; valid: high, low"):
        registry.create("neighborhood", "adaptive", eta=2)
    with pytest.raises(GraspkitError, match=r"neighborhood.eta: expected int, got 'two'"):
        registry.create("neighborhood", "ring", eta="two")
    with pytest.raises(GraspkitError, match="eta must be at least 1"):
        registry.create("neighborhood", "ring", eta=0)


def test_opt_pairs_resolve_to_the_selected_strategies():
    selected = {"quality": "l1", "neighborhood": "ring", "initializer": "kmeans", "reachability": "span"}
    got = registry.parse_opts(["eta=3", "quality.mu=0.5", "init.samples=9"], selected)
    assert got == {
        "quality": {"mu": "0.5"},
        "neighborhood": {"eta": "3"},
        "initializer": {"samples": "9"},
        "reachability": {},
    }
    with pytest.raises(GraspkitError, match=r"unknown option 'low'; valid: .*neighborhood.eta.*quality.mu"):
        registry.parse_opts(["low=1"], selected)
    with pytest.raises(GraspkitError, match="unknown option 'reachability.mu'"):
        registry.parse_opts(["reachability.mu=1"], selected)
    with pytest.raises(GraspkitError, match="expected key=value"):
        registry.parse_opts(["eta"], selected)
    built, used = registry.build(selected, ["eta=3", "samples=9"], {"quality": {"mu": 0.25, "edges": 6}})
    assert built["neighborhood"].eta == 3 and built["initializer"].samples == 9
    assert used["quality"] == {"mu": 0.25, "edges": 6} and used["initializer"]["clusters"] == 6


def test_option_parsing():
    flag = Option("gate", bool, True)
    assert flag.parse("no") is False and flag.parse("TRUE") is True
    with pytest.raises(ValueError, match="expected true/false"):
        flag.parse("maybe")
    assert Option("k", int, 1).parse("4") == 4


def invoke(*args: str):
    """graspkit in-process (sees the fixture's sys.path); exit code, stdout, stderr."""
    from typer.testing import CliRunner

    from graspkit.cli import app

    result = CliRunner().invoke(app, list(args))
    return result.exit_code, result.stdout, result.stderr


def test_cli_plugins_lists_every_group_and_broken_plugins(fake_plugin):
    code, out, _ = invoke("plugins", "--verbose")
    assert code == 0
    for group in registry.GROUPS:
        assert f"{group} (entry point group graspkit.{group})" in out
    assert "farthest" in out and "graspkit-fake 1.2.3" in out
    assert "--opt initializer.clusters (int, default 6)" in out
    assert "raises" in out and "5 broken plugin(s)" in out
    assert "--opt" not in invoke("plugins")[1]


def test_cli_selecting_a_broken_or_unknown_plugin_is_a_one_line_error(fake_plugin):
    for args, message in [
        (["--quality", "wrong-arity"], "does not satisfy the quality interface"),
        (["--quality", "raises"], "raises when built with its defaults: RuntimeError"),
        (["--reachability", "nope"], "unknown reachability 'nope'; available: bad-options, centroid, farthest"),
        (["--opt", "nope=1"], "unknown option 'nope'; valid: neighborhood.high"),
        (["--opt", "quality.mu=lots"], "quality.mu: expected float, got 'lots'"),
    ]:
        code, _, err = invoke("run", *args)
        assert code == 2 and err.count("\n") == 1 and message in err, err
    # the same through a real process: one line on stderr, exit status 2, no traceback
    out = cli("run", "--quality", "broken-import", path=fake_plugin)
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "Traceback" not in out.stderr
    assert "quality 'broken-import' from graspkit-fake 1.2.3: failed to import" in out.stderr


def test_cli_runs_with_a_plugin_strategy_and_records_its_options(fake_plugin, tmp_path):
    from graspkit.shapes import bean, write_off

    mesh = tmp_path / "bean.off"
    write_off(str(mesh), *bean(2))
    out = cli(
        "run", str(mesh), "--levels", "1", "--top-faces", "60", "--no-collision", "--workers", "1",
        "--reachability", "farthest", "--opt", "scale=0.5", "--quality", "l1-signed", "--mu", "0.8",
        "--json", str(tmp_path / "r.json"), "-q",
        path=fake_plugin,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    doc = json.loads((tmp_path / "r.json").read_text())
    assert doc["params"]["options"]["reachability"] == {"scale": 0.5}
    assert doc["params"]["options"]["quality"] == {"mu": 0.8, "edges": 8}


def test_a_plugin_failing_mid_search_is_a_one_line_error(fake_plugin, tmp_path):
    from graspkit.shapes import bean, write_off

    mesh = tmp_path / "bean.off"
    write_off(str(mesh), *bean(2))
    out = cli("run", str(mesh), "--levels", "1", "--top-faces", "60", "--no-collision", "--quality", "fails-later",
              "--json", str(tmp_path / "r.json"), path=fake_plugin)  # fmt: skip
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines()[-1].count("search failed in a strategy (quality fails-later") == 1
    assert "FloatingPointError: division by zero in my metric" in out.stderr
    assert not (tmp_path / "r.json").exists()


def test_l1_signed_is_l1_where_force_closed_and_a_slope_elsewhere():
    from graspkit.metrics import SignedL1
    from graspkit.quality import l1_quality

    level = testing.sphere_level()
    grasps = testing.random_grasps(level, 40, 3, seed=9)
    pts, nrm = level.midpoints[grasps], level.normals[grasps]
    plain, signed = l1_quality(pts, nrm, np.zeros(3)), SignedL1()(pts, nrm, np.zeros(3))
    closed = plain > 0
    assert closed.any() and (~closed).any()
    assert np.allclose(signed[closed], plain[closed], atol=1e-9)
    assert np.all(signed[~closed] <= 0) and np.any(signed[~closed] < -1e-3)
    # three contacts spreading from one pole towards the equator: the origin gets ever less deep
    # outside the hull, then inside (force closure, somewhere between 40 and 50 degrees for mu = 1)
    fine = testing.sphere_level(3)
    values = []
    for polar in np.radians([10, 20, 30, 40, 50]):
        targets = [(np.sin(polar) * np.cos(a), np.sin(polar) * np.sin(a), np.cos(polar)) for a in (0, 2.1, 4.2)]
        g = [int(np.argmin(np.linalg.norm(fine.midpoints - np.array(t), axis=1))) for t in targets]
        values.append(SignedL1()(fine.midpoints[g][None], fine.normals[g][None], np.zeros(3))[0])
    assert np.all(np.diff(values) > 0) and values[3] < 0 < values[4]
