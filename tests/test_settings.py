"""One declaration per setting: `Settings.check`, the CLI options, the viewer's limits, a result's
``params`` and docs/cli.md all follow it; errors name the keyword in Python and the flag on the
command line; numbers are numbers (numpy scalars too), the rest is refused naming the keyword."""

from __future__ import annotations

import ast
import inspect
import json
import math
from fractions import Fraction
from typing import Any

import numpy as np
import pytest
import typer
from conftest import REPO
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

import graspkit
from graspkit.cli import app
from graspkit.cli.docs import render
from graspkit.cli.options import settings_from, settings_options
from graspkit.errors import GraspkitError
from graspkit.settings import DEFAULTS, SPECS, Settings
from graspkit.shapes import icosphere, write_off
from graspkit.viewer.state import search_fields

#: the ranges graspkit has always accepted, written out by hand (the checks before the declarations):
#: (low, high, low exclusive); None: unbounded
RANGES: dict[str, tuple[float | None, float | None, bool]] = {
    "contacts": (2, None, False), "cone_edges": (3, 64, False), "levels": (0, 20, False),
    "top_faces": (4, None, False), "seed": (0, None, False), "restarts": (1, 100_000, False),
    "beam": (1, 64, False), "beam_max": (1, 64, False), "kicks": (0, 64, False), "workers": (0, None, False),
    "mu": (0.0, None, False), "reach": (0.0, None, False), "alpha": (0.0, 100.0, False),
    "time_budget": (0.0, None, True), "finger_radius": (0.0, None, True), "finger_length": (0.0, None, False),
}  # fmt: skip
INTS = {n for n, s in SPECS.items() if s.kind is int}
FLOATS = {n for n, s in SPECS.items() if s.kind is float}
#: the keys of a result's params, as graspkit has always written them (result schema graspkit.result/1)
RUN_PARAMS = {"contacts", "mu", "cone_edges", "reach", "alpha", "levels", "top_faces", "neighborhood", "quality",
              "reachability", "init", "options", "seed", "restarts", "objective", "beam", "beam_max", "kicks",
              "time_budget", "exhaustive", "version"}  # fmt: skip
FAST = {"levels": 1, "top_faces": 40, "fingertip": False, "beam": 1, "neighborhood": "1"}


@pytest.fixture(scope="module")
def sphere_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("settings") / "sphere.off"
    write_off(str(path), *icosphere(2))
    return path


def commands() -> dict[str, Any]:
    return typer.main.get_command(app).commands


def options_of(command: str) -> dict[str, Any]:
    return {p.name: p for p in commands()[command].params if p.param_type_name == "option"}


# --------------------------------------------------------------------------- the declarations


def test_every_field_is_declared_once_with_unique_flags():
    assert list(SPECS) == [f for f in Settings.__dataclass_fields__]
    flags = [f for s in SPECS.values() for f in s.flags]
    assert len(flags) == len(set(flags)), flags
    assert all(s.help and s.flag.startswith("--") for s in SPECS.values())
    assert set(RANGES) == INTS | FLOATS
    for name, (low, high, low_open) in RANGES.items():
        s = SPECS[name]
        assert (s.low, s.high, s.low_open, s.high_open) == (low, high, low_open, False), name
    assert DEFAULTS.check() is DEFAULTS


def test_check_accepts_exactly_the_declared_ranges():
    for name, (low, high, low_open) in RANGES.items():
        step = 1 if name in INTS else 1e-9
        inside = [low + step if low_open else low] + ([high] if high is not None else [10**6])
        outside = [low] if low_open else [low - step]
        if high is not None:
            outside.append(high + step)
        for value in inside:
            assert getattr(Settings(**{name: value}).check(), name) == value, (name, value)
        for value in outside:
            with pytest.raises(GraspkitError, match=f"^{name}: must be") as err:
                Settings(**{name: value}).check()
            assert repr(value) in str(err.value) or str(value) in str(err.value)


@given(st.sampled_from(sorted(RANGES)), st.one_of(st.integers(-(10**6), 10**6), st.floats(-1e6, 1e6)))
@settings(max_examples=300, deadline=None)
def test_check_agrees_with_the_hand_written_ranges(name, value):
    low, high, low_open = RANGES[name]
    if name in INTS and isinstance(value, float):
        value = float(value)  # a float for an integer setting is refused whatever its value
        ok = False
    else:
        ok = (value > low if low_open else value >= low) and (high is None or value <= high)
    if ok:
        assert getattr(Settings(**{name: value}).check(), name) == value
    else:
        with pytest.raises(GraspkitError, match=f"^{name}: "):
            Settings(**{name: value}).check()


def test_other_checks_name_the_keyword():
    for changes, problem in (
        ({"objective": "best"}, "objective: unknown value 'best'; choose feasible or paper"),
        ({"neighborhood": "9"}, "neighborhood: ring order must be 1..4, got 9"),
        ({"options": {"quality": 3}}, "options: options must map a group"),
        ({"exhaustive": 1}, "exhaustive: must be True or False"),
        ({"objective": 1}, "objective: must be text, got 1"),
        ({"time_budget": math.inf}, "time_budget: must be a finite number in (0, inf)"),
    ):
        with pytest.raises(GraspkitError) as err:
            Settings(**changes).check()
        assert str(err.value).startswith(problem), str(err.value)


# --------------------------------------------------------------------------- numbers as numbers

NUMPY_INTS = [np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16, np.uint32, np.uint64]


@given(st.sampled_from(sorted(INTS)), st.integers(0, 64), st.sampled_from([int, *NUMPY_INTS]))
@settings(max_examples=200, deadline=None)
def test_any_integral_is_an_int(name, value, kind):
    s = Settings(**{name: kind(value)})
    assert type(getattr(s, name)) is int and getattr(s, name) == value
    assert json.dumps(s.to_dict()) == json.dumps(Settings(**{name: value}).to_dict())


@given(
    st.sampled_from(sorted(FLOATS)),
    st.floats(0.001, 99.0),
    st.sampled_from([float, np.float16, np.float32, np.float64]),
)
@settings(max_examples=200, deadline=None)
def test_any_real_is_a_float(name, value, kind):
    given_value = kind(value)
    s = Settings(**{name: given_value}).check()
    assert type(getattr(s, name)) is float and getattr(s, name) == float(given_value)
    assert json.loads(json.dumps(s.params()))["mu"] == s.mu


def test_numbers_are_normalised_and_the_rest_refused():
    s = Settings(contacts=np.int64(4), mu=np.float32(0.5), reach=Fraction(1, 4), alpha=3)
    assert (type(s.contacts), type(s.mu), type(s.reach), type(s.alpha)) == (int, float, float, float)
    assert (s.contacts, s.mu, s.reach, s.alpha) == (4, 0.5, 0.25, 3.0)
    assert s.params() == Settings(contacts=4, mu=0.5, reach=0.25, alpha=3.0).params()
    bad: list[tuple[str, Any]] = [
        ("contacts", True), ("contacts", np.bool_(True)), ("contacts", 3.0), ("contacts", "3"), ("contacts", None),
        ("contacts", np.float64(3)), ("mu", False), ("mu", "0.5"), ("mu", math.nan), ("mu", np.float32("nan")),
        ("mu", math.inf), ("mu", -math.inf), ("mu", 1j), ("mu", [0.5]), ("reach", object()), ("seed", 2.5),
        ("time_budget", "10"), ("finger_radius", math.nan), ("levels", np.array([2])),
    ]  # fmt: skip
    for name, value in bad:
        with pytest.raises(GraspkitError, match=f"^{name}: "):
            Settings(**{name: value}).check()


def test_synthesize_takes_numpy_scalars_and_mappings(sphere_file):
    plain = graspkit.synthesize(sphere_file, contacts=3, mu=0.5, seed=2, **FAST)
    numpy = graspkit.synthesize(sphere_file, contacts=np.int64(3), mu=np.float32(0.5), seed=np.uint8(2), **FAST)
    mapping = graspkit.synthesize(sphere_file, {"contacts": 3, "mu": 0.5, "seed": 2, **FAST})
    for res in (numpy, mapping):
        assert res.doc["grasp"]["faces"] == plain.doc["grasp"]["faces"]
        assert res.doc["params"] == plain.doc["params"]
        assert json.dumps(res.doc["params"]) == json.dumps(plain.doc["params"])
    assert Settings.of(None) == DEFAULTS and Settings.of({}) == DEFAULTS
    s = Settings(mu=0.3)
    assert Settings.of(s) is s
    for bad, problem in ((3, "settings: expected a Settings or a mapping of its fields, got int"),
                         ("mu=0.5", "settings: expected a Settings"), ({"bogus": 1}, "bogus: unknown setting"),
                         ({1: 2}, "settings: setting names must be strings")):  # fmt: skip
        with pytest.raises(GraspkitError) as err:
            graspkit.synthesize(sphere_file, bad)
        assert str(err.value).startswith(problem) and "\n" not in str(err.value)
    with pytest.raises(GraspkitError, match="^contacts: must be an integer >= 2, got 1$"):
        graspkit.synthesize(sphere_file, contacts=np.int64(1))
    with pytest.raises(GraspkitError, match="^mu: must be a finite number in"):
        graspkit.synthesize(sphere_file, mu="0.5")


# --------------------------------------------------------------------------- params, generated


def test_params_follow_the_declaration(sphere_file):
    assert set(Settings().params()) == RUN_PARAMS
    s = Settings(mu=0.7, seed=3, quality="l1", time_budget=2.0)
    back = Settings.from_result({"params": s.params(), "collision": {"enabled": True}})
    assert back == s
    res = graspkit.api.sample(sphere_file, samples=200, mu=0.8, seed=4)
    assert set(res.doc["params"]) == {"method", "contacts", "mu", "cone_edges", "reach", "alpha", "levels", "samples",
                                      "batches", "quality", "reachability", "seed", "restarts", "exhaustive",
                                      "version"}  # fmt: skip
    assert res.doc["params"]["levels"] == 0 and res.doc["params"]["mu"] == 0.8 and res.doc["params"]["restarts"] == 1
    res = graspkit.api.close(sphere_file, levels=1, top_faces=40, mu=0.8)
    assert set(res.doc["params"]) == {"method", "approach", "contacts", "mu", "cone_edges", "reach", "alpha", "levels",
                                      "top_faces", "init", "options", "quality", "reachability", "seed", "restarts",
                                      "version"}  # fmt: skip
    assert res.doc["params"]["quality"] == "l1" and res.doc["params"]["levels"] == 1


# --------------------------------------------------------------------------- the command line, generated


def test_run_and_batch_options_are_the_declarations():
    run, batch = options_of("run"), options_of("batch")
    for name, spec in SPECS.items():
        key = {"options": "opt", "cache": "no_cache", "fingertip": "no_collision"}.get(name, name)
        opt = run[key]
        assert opt.opts == list(spec.flags) and opt.help == spec.help, name
        assert opt.rich_help_panel == spec.panel
        if spec.kind in (int, float):
            closed = spec.parse_range and not spec.low_open
            assert opt.min == (spec.low if closed else None) and opt.max == spec.high, name
            assert opt.default == getattr(DEFAULTS, name)
        if name != "workers":  # batch's --workers is its Dask workers'
            b = batch[key]
            assert (b.opts, b.help, b.min, b.max, b.default) == (opt.opts, opt.help, opt.min, opt.max, opt.default)
    assert batch["workers"].opts == ["--workers", "-j"]
    assert {"json_out", "quiet", "report_dir"} <= set(run) and "json_out" not in batch
    sample, close, view = options_of("sample"), options_of("close"), options_of("view")
    assert {"contacts", "mu", "reach", "seed", "exhaustive"} <= set(sample) and "levels" not in sample
    assert {"levels", "init", "opt", "restarts"} <= set(close) and "no_collision" not in close
    assert view["fingertip"].opts == ["--collision"] and view["fingertip"].secondary_opts == ["--no-collision"]
    assert all(view[n].default is None for n in ("contacts", "mu", "reach", "seed", "restarts", "levels", "fingertip"))


def test_cli_errors_name_the_flag(sphere_file, tmp_path):
    runner = CliRunner()
    out = tmp_path / "r.json"
    cases = [
        (["run", "--time-budget", "0"], "--time-budget: must be a finite number in (0, inf), got 0.0"),
        (["run", "--finger-radius", "nan"], "--finger-radius: must be a finite number in (0, inf), got nan"),
        (["run", "--objective", "best"], "--objective: unknown value 'best'; choose feasible or paper"),
        (["run", "--neighborhood", "7"], "--neighborhood: ring order must be 1..4, got 7"),
        (["sample", "--mu", "inf"], "--mu: must be a finite number in [0, inf), got inf"),
        (["batch", str(sphere_file), "--out", str(tmp_path / "b"), "--time-budget", "-1"], "--time-budget: must be"),
    ]
    for args, message in cases:
        res = runner.invoke(app, [*args, "--json", str(out)] if args[0] != "batch" else args)
        assert res.exit_code == 2, (args, res.output)
        assert res.output.strip() == f"graspkit: error: {message}" or message in res.output, (args, res.output)
        assert len(res.output.strip().splitlines()) == 1 and not out.exists()
    assert not (tmp_path / "b").exists()


def test_strategy_and_command_errors_name_the_keyword_in_python_and_the_flag_on_the_command_line(sphere_file, tmp_path):
    """Registry, certify and close errors: ``quality: ...`` from Python, ``--quality: ...`` from the CLI."""
    from graspkit.certification import certify
    from graspkit.plugin import registry

    fast = {**FAST, "restarts": 1}
    python = [
        (lambda: registry.create("quality", "nope"), "quality: unknown quality 'nope'; available: "),
        (lambda: registry.get("initializer", "nope"), "init: unknown initializer 'nope'; available: "),
        (lambda: registry.create("quality", "l1", edges=2), "quality: quality 'l1': edges must be an integer in [3, 64]"),
        (lambda: registry.build({"quality": "l1"}, (), None, {"quality": {"nope": 1}}),
         "options: quality 'l1' has no option 'nope'; valid: edges, mu"),
        (lambda: registry.parse_opts(["mu"], {"quality": "l1"}), "options: expected key=value, got 'mu'"),
        (lambda: graspkit.synthesize(sphere_file, quality="nope", **fast), "quality: unknown quality 'nope'"),
        (lambda: graspkit.synthesize(sphere_file, init=object(), **fast), "init: object: does not satisfy"),
        (lambda: graspkit.synthesize(sphere_file, options={"renderer": {"x": 1}}, **fast), "options: options for 'renderer'"),
        (lambda: graspkit.synthesize(sphere_file, finger_radius=100.0, **{**FAST, "fingertip": True}), "finger_radius: a fingertip"),
        (lambda: certify(sphere_file, gap=1.5, **fast), "gap: must be a number in [0, 1), got 1.5"),
        (lambda: certify(sphere_file, time_budget=-1.0, **fast), "time_budget: must be a finite number of seconds"),
        (lambda: certify(sphere_file, quality="l1-signed", **fast), "quality: certify bounds only the 'l1' quality"),
        (lambda: graspkit.close(sphere_file, approach="sideways"), "approach: must be 'normal' or 'center'"),
    ]  # fmt: skip
    for call, message in python:
        with pytest.raises(GraspkitError) as err:
            call()
        assert str(err.value).startswith(message), (message, str(err.value))
    runner = CliRunner()
    small = ["--levels", "1", "--top-faces", "40", "--restarts", "1"]
    cli = [
        (["run", "--quality", "nope"], "--quality: unknown quality 'nope'; available: "),
        (["run", "--init", "nope"], "--init: unknown initializer 'nope'; available: "),
        (["run", "--opt", "quality.edges=2"], "--quality: quality 'l1': edges must be an integer in [3, 64], got 2"),
        (["run", "--opt", "nope=1"], "--opt: unknown option 'nope'; valid: "),
        (["run", "--finger-radius", "100"], "--finger-radius: a fingertip of radius 100"),
        (["certify", "--gap", "1.5"], "--gap: must be a number in [0, 1), got 1.5"),
        (["certify", "--time-budget", "-1"], "--time-budget: must be a finite number of seconds > 0"),
        (["certify", "--quality", "l1-signed"], "--quality: certify bounds only the 'l1' quality"),
        (["close", "--approach", "sideways"], "--approach: must be 'normal' or 'center'"),
    ]
    for args, message in cli:
        out = tmp_path / "r.json"
        res = runner.invoke(app, [args[0], str(sphere_file), *args[1:], *small, "--json", str(out)])
        assert res.exit_code == 2, (args, res.output)
        assert res.output.startswith(f"graspkit: error: {message}"), (args, res.output)
        assert len(res.output.strip().splitlines()) == 1 and not out.exists(), (args, res.output)


def test_a_new_command_reuses_the_settings_options():
    """How a new command (`graspkit warm`, `certify`) takes every `run` option but the workers."""
    seen: list[Settings] = []
    cli = typer.Typer()

    @cli.command()
    @settings_options(exclude=("workers",))
    def mine(quiet: bool = typer.Option(False, "--quiet"), **given: Any) -> None:
        seen.append(settings_from(given))

    runner = CliRunner()
    res = runner.invoke(cli, ["--mu", "0.5", "-m", "4", "--no-collision", "--opt", "neighborhood.high=3"])
    assert res.exit_code == 0, res.output
    assert seen[-1].replace(options={}) == Settings(mu=0.5, contacts=4, fingertip=False)
    assert seen[-1].options["neighborhood"] == {"high": "3"}  # parsed as `run` parses it (strategy's own types later)
    res = runner.invoke(cli, ["--workers", "2"])
    assert res.exit_code == 2 and "--workers" in res.output
    with pytest.raises(TypeError, match="unknown settings"):
        settings_options(include=("bogus",))
    with pytest.raises(TypeError, match="must take"):
        settings_options()(lambda quiet=False: None)
    with pytest.raises(TypeError, match="declares"):

        @settings_options()
        def clash(mu: float = 1.0, **given: Any) -> None: ...


def test_viewer_fields_are_the_declared_ones_inside_their_ranges():
    fields = search_fields()
    assert [f.name for f in fields] == [n for n, s in SPECS.items() if s.viewer is not None]
    assert {f.name for f in fields} == {"contacts", "mu", "reach", "seed", "restarts"}
    for f in fields:
        spec = SPECS[f.name]
        assert f.integer == (spec.kind is int) and f.low < f.high
        assert spec.problem(f.low) is None and spec.problem(f.high) is None
        assert spec.problem(getattr(DEFAULTS, f.name)) is None and f.low <= getattr(DEFAULTS, f.name) <= f.high


def test_committed_cli_docs_are_the_generated_ones():
    text = render()
    assert (REPO / "docs" / "cli.md").read_text() == text, "regenerate: python -m graspkit.cli.docs > docs/cli.md"
    for name in commands():
        assert f"## graspkit {name}\n" in text
    for spec in SPECS.values():
        assert f"`{spec.flag}`" in text and spec.help in text


# --------------------------------------------------------------------------- no default restated

#: settings whose default a function or class elsewhere might write again, and the other names
#: graspkit's functions give them (``edges`` for the cone edges k, ``steps`` for the levels u)
RESTATABLE = ("contacts", "mu", "cone_edges", "reach", "alpha", "levels", "top_faces", "neighborhood", "objective",
              "beam", "beam_max", "kicks", "exhaustive")  # fmt: skip
ALIASES = {"edges": "cone_edges", "steps": "levels"}


def _restated_defaults(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, what) of every literal equal to a setting's declared default given as the default of a
    parameter, dataclass field or `Option` of that setting's name, and of every literal 1e-7 (the
    force-closure tolerance) but `quality.FORCE_CLOSURE_TOL`'s own."""
    setting = {n: n for n in RESTATABLE} | ALIASES
    tol = 1e-7

    def restated(name: str, value: ast.expr | None) -> bool:
        return (name in setting and isinstance(value, ast.Constant) and value.value is not None
                and type(value.value) is type(getattr(DEFAULTS, setting[name]))
                and value.value == getattr(DEFAULTS, setting[name]))  # fmt: skip

    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            a = node.args
            positional = a.posonlyargs + a.args
            pairs = [*zip(positional[len(positional) - len(a.defaults) :], a.defaults, strict=True),
                     *zip(a.kwonlyargs, a.kw_defaults, strict=True)]  # fmt: skip
            found += [(d.lineno, f"{p.arg}={d.value!r}") for p, d in pairs if restated(p.arg, d)]
        elif (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and restated(node.target.id, node.value)
        ):
            found.append((node.lineno, f"{node.target.id} = {node.value.value!r}"))  # type: ignore[union-attr]
        elif isinstance(node, ast.Call) and getattr(node.func, "id", getattr(node.func, "attr", None)) == "Option":
            args = [*node.args, *(k.value for k in node.keywords if k.arg in ("name", "default"))]
            if len(args) >= 3 and isinstance(args[0], ast.Constant) and restated(str(args[0].value), args[2]):
                found.append((node.lineno, f"Option({args[0].value!r}, ..., {args[2].value!r})"))  # type: ignore[union-attr]
        elif isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant) and node.value.value == tol:
            if [getattr(t, "id", None) for t in node.targets] != ["FORCE_CLOSURE_TOL"]:
                found.append((node.lineno, f"{ast.unparse(node)}"))
        elif isinstance(node, ast.Compare):
            if any(isinstance(x, ast.Constant) and x.value == tol for x in (node.left, *node.comparators)):
                found.append((node.lineno, ast.unparse(node)))
    return found


def test_the_literal_check_finds_restated_defaults():
    """The check below, on code written the way graspkit's was before the declarations."""
    old = """
def l1_quality(points, normals, center, mu: float = 1.0, edges: int = 8): ...
class Strategies:
    reach: float = 0.5
    alpha: float = 4.0
    kicks: int = 6
OPTIONS = (Option("mu", float, 1.0, "friction"),)
feasible = q > 1e-7
def build(mesh, steps: int = 4, top_faces: int = 100, min_faces: int = 8): ...
"""
    new = """
def l1_quality(points, normals, center, mu: float = DEFAULTS.mu, edges: int = DEFAULTS.cone_edges): ...
class Part:
    alpha: float = 1.0  # an opacity, not the penalty factor
def ring(adjacency, faces, eta: int = 1, steps: int = 2): ...
feasible = q > FORCE_CLOSURE_TOL
"""
    assert sorted(_restated_defaults(ast.parse(old))) == [
        (2, "edges=8"), (2, "mu=1.0"), (4, "reach = 0.5"), (5, "alpha = 4.0"), (6, "kicks = 6"),
        (7, "Option('mu', ..., 1.0)"), (8, "q > 1e-07"), (9, "steps=4"), (9, "top_faces=100"),
    ]  # fmt: skip
    assert _restated_defaults(ast.parse(new)) == []


def test_no_default_of_a_setting_is_restated_as_a_literal():
    """Settings' defaults (and the force-closure tolerance) are declared once: graspkit, its plugins
    and examples take them from `graspkit.settings.DEFAULTS` (or `quality.FORCE_CLOSURE_TOL`)."""
    files = [p for root in ("graspkit", "plugins", "examples") for p in sorted((REPO / root).rglob("*.py"))]
    assert len(files) > 50
    restated = [f"{path.relative_to(REPO)}:{line}: {what}"
                for path in files if path != REPO / "graspkit" / "settings.py"
                for line, what in _restated_defaults(ast.parse(path.read_text(), str(path)))]  # fmt: skip
    assert not restated, "take these from graspkit.settings.DEFAULTS:\n" + "\n".join(restated)


def test_public_defaults_are_the_declared_ones():
    """What a Python user gets from the functions and classes that take a setting is the setting's default."""
    from graspkit import hierarchy, infeasibility, metrics, multilevel, quality
    from graspkit.study import baselines

    def defaults(obj: Any) -> dict[str, Any]:
        return {n: p.default for n, p in inspect.signature(obj).parameters.items() if p.default is not p.empty}

    for obj in (quality.primitive_wrenches, quality.l1_quality, quality.L1, metrics.signed_l1_quality, metrics.SignedL1,
                infeasibility.prove_no_force_closure, multilevel.Strategies, hierarchy.build, baselines.sample_batch):  # fmt: skip
        got = {n: v for n, v in defaults(obj).items() if n in RESTATABLE or n in ALIASES}
        assert got, obj
        assert got == {n: getattr(DEFAULTS, ALIASES.get(n, n)) for n in got}, obj
    assert {o.name: o.default for o in quality.L1.options} == {"mu": DEFAULTS.mu, "edges": DEFAULTS.cone_edges}
    l1 = quality.L1()
    assert (l1.mu, l1.edges) == (DEFAULTS.mu, DEFAULTS.cone_edges)


def test_l1_takes_its_ranges_from_the_declaration():
    from graspkit.quality import L1

    for mu, edges in (
        (-0.1, 8),
        (math.nan, 8),
        (1.0, SPECS["cone_edges"].low - 1),
        (1.0, SPECS["cone_edges"].high + 1),
    ):
        with pytest.raises(ValueError, match="^mu must be a finite number in|^edges must be an integer in"):
            L1(mu, int(edges))
    assert L1(0.0, int(SPECS["cone_edges"].high)).edges == SPECS["cone_edges"].high


def test_the_study_sizes_are_declared_once():
    """`graspkit experiment`'s --runs/--samples/--restarts and `study.Config` take their defaults from
    `settings.STUDY_DEFAULTS` (changing the declaration changes both)."""
    import dataclasses

    import typer

    from graspkit.cli.app import app
    from graspkit.settings import STUDY_DEFAULTS
    from graspkit.study import Config

    command = typer.main.get_command(app).commands["experiment"]
    options = {p.name: p.default for p in command.params}
    for name in ("runs", "samples", "restarts"):
        assert options[name] == getattr(STUDY_DEFAULTS, name) == getattr(Config(), name)
    assert dataclasses.asdict(STUDY_DEFAULTS) == {"runs": 100, "samples": 50_000, "restarts": 64}  # the paper's
