"""A third-party plugin written against `graspkit.plugin` alone passes `graspkit.testing`, check by check.

The strategies below import nothing of graspkit but `graspkit.plugin` (as the issue asks of a
plugin author); `graspkit.testing.parametrize` turns each conformance property into its own test.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull, QhullError

from graspkit import plugin, testing
from graspkit.plugin import Option, primitive_wrenches


class HullL1:
    """L1 quality by scipy's hull of the primitive wrenches (an independent route to l1_quality)."""

    options = (Option("mu", float, 1.0, "friction"), Option("edges", int, 8, "cone edges"))

    def __init__(self, mu: float = 1.0, edges: int = 8) -> None:
        self.mu, self.edges = mu, edges

    def __call__(self, points: np.ndarray, normals: np.ndarray, center: np.ndarray) -> np.ndarray:
        out = np.zeros(len(points))
        for b in range(len(points)):
            w = primitive_wrenches(points[b], normals[b], center, self.mu, self.edges).reshape(-1, 6)
            try:
                hull = ConvexHull(w)
            except QhullError:
                continue  # flat wrench set: the origin is not interior
            offsets = -hull.equations[:, 6]  # facet planes n.x + d = 0 with outward unit n: distance -d
            out[b] = max(0.0, float(offsets.min()))
        return out


class Farthest:
    """Largest contact distance from the origin."""

    def __call__(self, points: np.ndarray) -> np.ndarray:
        return np.linalg.norm(points, axis=2).max(axis=1)


class OneRing:
    """Each contact's face and the faces sharing a vertex with it."""

    def __call__(self, adjacency, grasp: np.ndarray, force_closed: bool) -> list[np.ndarray]:
        return [np.union1d(adjacency[int(f)].indices, [int(f)]).astype(np.int64) for f in grasp]


class SpreadStart:
    """Two starts of distinct allowed faces drawn by the seeded generator."""

    def __call__(self, level, contacts: int, rng: np.random.Generator, objective) -> np.ndarray:
        allowed = np.arange(level.n_faces) if objective.allowed is None else np.flatnonzero(objective.allowed)
        return np.stack([rng.choice(allowed, size=contacts, replace=False) for _ in range(2)]).astype(np.int64)


@testing.parametrize("quality", HullL1, reference="l1")
def test_hull_l1_conforms(check):
    check()


@testing.parametrize("reachability", Farthest)
def test_farthest_conforms(check):
    check()


@testing.parametrize("neighborhood", OneRing)
def test_one_ring_conforms(check):
    check()


@testing.parametrize("initializer", SpreadStart, contacts=(2, 3, 4))
def test_spread_start_conforms(check):
    check()


def test_each_property_is_its_own_named_check():
    names = [c.name for c in testing.checks("quality", HullL1, reference="l1")]
    assert names[:2] == ["quality:interface", "quality:declared_options"]
    assert {"quality:contact_order_invariant", "quality:matches_reference", "quality:level_fast_path"} <= set(names)
    assert len(names) == len(set(names))


def test_failures_are_listed_by_check_name():
    class Biased(HullL1):
        def __call__(self, points, normals, center):
            return super().__call__(points, normals, center) + 0.01 * points[:, 0, 0]  # order-dependent, not L1

    with pytest.raises(testing.PluginCheckError) as err:
        testing.check_plugin("quality", Biased, reference="l1")
    text = str(err.value)
    assert "quality:contact_order_invariant" in text and "quality:matches_reference" in text
    assert "quality:interface" not in text

    class BadOption:
        options = (Option("eta", int, "two", "ring order"),)

        def __call__(self, adjacency, grasp, force_closed):
            return OneRing()(adjacency, grasp, force_closed)

        def __init__(self, eta="two"):
            pass

    with pytest.raises(testing.PluginCheckError, match="neighborhood:declared_options: option 'eta'"):
        testing.check_plugin("neighborhood", BadOption)


def test_the_reference_check_compares_values():
    class HalfL1(HullL1):
        def __call__(self, points, normals, center):
            return 0.5 * super().__call__(points, normals, center)

    check = {c.name: c for c in testing.checks("quality", HalfL1, reference="l1")}["quality:matches_reference"]
    with pytest.raises(testing.PluginCheckError, match="differs from the reference"):
        check()
    p3, n3, _ = testing.analytic_grasps()
    from graspkit.quality import l1_quality

    # the equator triple on the unit sphere is force-closed: a positive reference value
    assert float(np.ravel(l1_quality(p3[0], n3[0], np.zeros(3), 1.0, 8))[0]) > 0


def test_graspkits_own_strategies_pass_their_checks():
    from graspkit.plugin import registry

    for group in registry.SEARCH_GROUPS:
        for name, entry in registry.entries(group).items():
            if entry.distribution != registry.OWN:
                continue
            settings = {"reference": "l1"} if (group, name) == ("quality", "l1") else {}
            if (group, name) == ("quality", "l1-signed"):
                settings = {"force_closure": True}
            testing.check_plugin(group, entry.load(), **settings)


def test_the_renderers_are_a_full_strategy_group():
    from graspkit.plugin import registry

    found = registry.entries("renderer")
    assert {"open3d", "osmesa"} <= set(found)
    assert found["open3d"].problem is None and found["open3d"].distribution == registry.OWN
    lines = "\n".join(registry.listing(groups=("renderer",)))
    assert "renderer (entry point group graspkit.renderer)" in lines and "open3d" in lines
    assert plugin.Renderer in plugin.PROTOCOLS.values()

    class NoRender:
        name, install_hint = "x", ""

    assert "render(scene, camera)" in registry.interface_problem("renderer", NoRender())


@pytest.mark.slow
def test_open3d_renderer_passes_the_renderer_checks():
    import subprocess
    import sys

    code = (
        "from graspkit.testing import check_renderer_plugin; from graspkit.render import Open3DRenderer; "
        "check_renderer_plugin(Open3DRenderer); print('ok', flush=True); import os; os._exit(0)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.stdout.strip().endswith("ok"), proc.stderr[-2000:]


class _Physical(HullL1):
    """HullL1 with one physical property broken by `kind` (the conformance suite must name it)."""

    def __init__(self, mu: float = 1.0, edges: int = 8, kind: str = "") -> None:
        super().__init__(mu, edges)
        self.kind = kind

    def __call__(self, points, normals, center):
        if self.kind == "ignores_mu":
            return HullL1(1.0, self.edges)(points, normals, center)
        if self.kind == "ignores_centre":
            return super().__call__(points - center, normals, np.zeros(3)) * 0 + HullL1(self.mu, self.edges)(
                points, normals, np.zeros(3)
            )
        if self.kind == "negative":  # an L-inf-like score shifted below zero on force-closed grasps
            return super().__call__(points, normals, center) - 0.05
        if self.kind == "one_sided":  # credits grasps whose normals all point one way
            return super().__call__(points, normals, center) + np.maximum(0.0, -normals[:, :, 2].mean(axis=1))
        if self.kind == "falls_with_mu":  # less quality with more friction
            return HullL1(1.0, self.edges)(points, normals, center) * (1.5 - self.mu)
        return super().__call__(points, normals, center)


def _factory(kind: str):
    class Broken(_Physical):
        def __init__(self, mu: float = 1.0, edges: int = 8) -> None:
            super().__init__(mu, edges, kind)

    Broken.__name__ = f"Broken_{kind}"
    return Broken


@pytest.fixture(scope="module")
def unbroken_report() -> dict[str, str]:
    """The conformance report of `_Physical` with nothing broken, computed once for the module:
    every case below compares against the same deterministic run of every check."""
    return testing.check_plugin("quality", _factory(""))


@pytest.mark.parametrize(
    "kind, check",
    [("ignores_mu", "quality:non_decreasing_in_mu"), ("falls_with_mu", "quality:non_decreasing_in_mu"),
     ("ignores_centre", "quality:depends_on_centre"), ("negative", "quality:force_closed_non_negative"),
     ("one_sided", "quality:half_space_not_force_closed")],
)  # fmt: skip
def test_physically_wrong_metrics_fail_the_named_property(kind, check, unbroken_report):
    with pytest.raises(testing.PluginCheckError) as err:
        testing.check_plugin("quality", _factory(kind))
    assert check in str(err.value), str(err.value)
    assert unbroken_report is not None  # the unbroken metric passes all (check_plugin raised nothing)


def test_a_metric_ignoring_the_centre_is_not_translation_invariant_either():
    class AboutOrigin(HullL1):
        def __call__(self, points, normals, center):
            return super().__call__(points, normals, np.zeros(3))

    with pytest.raises(testing.PluginCheckError) as err:
        testing.check_plugin("quality", AboutOrigin)
    text = str(err.value)
    assert "quality:translation_invariant" in text and "quality:depends_on_centre" in text


def test_checks_with_nothing_to_test_are_skipped_not_passed():
    report = testing.check_plugin("quality", HullL1)
    assert report["quality:matches_reference"].startswith("skipped: no reference given")
    assert report["quality:level_fast_path"].startswith("skipped: no for_level fast path")
    assert report["quality:batch_shape"] == "passed"
    with_ref = testing.check_plugin("quality", HullL1, reference="l1")
    assert with_ref["quality:matches_reference"] == "passed"
    no_fc = testing.check_plugin("quality", HullL1, force_closure=False)
    assert no_fc["quality:spread_grasp_force_closed"].startswith("skipped: force_closure=False")

    class NoMu:
        def __call__(self, points, normals, center):
            return HullL1()(points, normals, center)

    assert testing.check_plugin("quality", NoMu)["quality:non_decreasing_in_mu"].startswith(
        "skipped: the metric declares no mu"
    )


@testing.parametrize("quality", HullL1)
def test_parametrize_reports_a_skipped_check_as_skipped(check, request):
    check()  # matches_reference and level_fast_path end in pytest.skip with their reasons


def test_a_metric_returning_strings_is_refused_not_coerced():
    class Text(HullL1):
        def __call__(self, points, normals, center):
            return np.array([str(v) for v in super().__call__(points, normals, center)])

    with pytest.raises(testing.PluginCheckError, match="quality:batch_shape: .*dtype <U"):
        testing.check_plugin("quality", Text)
    from graspkit.plugin import contracts

    with pytest.raises(contracts.StrategyFault, match="returned <U3 values, not numbers"):
        contracts.values("quality", np.array(["0.5", "0.1"]), 2, "the quality")
    with pytest.raises(contracts.StrategyFault, match="returned bool values, not numbers"):
        contracts.values("quality", np.array([True, False]), 2, "the quality")
    assert contracts.values("quality", [0.5, 1], 2, "the quality").dtype == np.float64
