"""One declaration per setting: `Settings.check`, the CLI options, the viewer's limits, a result's
``params`` and docs/cli.md all follow it; errors name the keyword in Python and the flag on the
command line; numbers are numbers (numpy scalars too), the rest is refused naming the keyword."""

from __future__ import annotations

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
