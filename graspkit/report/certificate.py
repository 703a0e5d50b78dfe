"""A certified result's certificate (`graspkit certify`) as the report and the viewer show it.

`certificate_of` reads ``doc["certificate"]`` checked (a result written by hand or by an older
graspkit gets a one-line error naming the field, never a traceback); the other functions turn it
into the words and numbers both show, so the report's section and the viewer's panel say the same.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from graspkit.errors import GraspkitError

#: the fields shown, and what each must be (None allowed where the certificate writes null)
_NUMBERS = ("gap", "seconds", "requested_gap")
_NULLABLE = ("upper_bound", "best", "seed_best")
_COUNTS = ("nodes", "open_nodes", "leaves")
_FLAGS = ("proven_optimal", "exhausted")
_TEXTS = ("stopped", "objective", "bounded", "grasp_space")

#: why the branch and bound stopped, in words (`certification.Certificate.stopped`)
STOPPED = {
    "gap": "the gap reached the requested gap",
    "exhausted": "every node was closed",
    "time budget": "the time budget ran out",
    "open-node limit": "the open-node limit (memory) was reached",
}


def _number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def certificate_of(doc: dict[str, Any], where: str = "result") -> dict[str, Any] | None:
    """The document's ``certificate`` (None when it has none), checked: GraspkitError naming the field."""
    cert = doc.get("certificate")
    if cert is None:
        return None
    if not isinstance(cert, dict):
        raise GraspkitError(where, "certificate: not an object")
    for key in (*_NUMBERS, *_NULLABLE, *_COUNTS, *_FLAGS, *_TEXTS, "relaxations"):
        if key not in cert:
            raise GraspkitError(where, f"certificate.{key}: missing")
    for key in _NUMBERS:
        if not _number(cert[key]) or cert[key] < 0:
            raise GraspkitError(where, f"certificate.{key}: expected a finite number >= 0, got {cert[key]!r}")
    for key in _NULLABLE:
        if cert[key] is not None and not _number(cert[key]):
            raise GraspkitError(where, f"certificate.{key}: expected a finite number or null, got {cert[key]!r}")
    for key in _COUNTS:
        if isinstance(cert[key], bool) or not isinstance(cert[key], int) or cert[key] < 0:
            raise GraspkitError(where, f"certificate.{key}: expected an integer >= 0, got {cert[key]!r}")
    for key in _FLAGS:
        if not isinstance(cert[key], bool):
            raise GraspkitError(where, f"certificate.{key}: expected true or false, got {cert[key]!r}")
    for key in _TEXTS:
        if not isinstance(cert[key], str):
            raise GraspkitError(where, f"certificate.{key}: expected a string, got {cert[key]!r}")
    rel = cert["relaxations"]
    if not isinstance(rel, list) or not all(isinstance(r, str) for r in rel):
        raise GraspkitError(where, f"certificate.relaxations: expected a list of strings, got {rel!r}")
    return cert


def value(x: float | None) -> str:
    """An objective value as the summary line prints it (4 decimals), 'none' for null."""
    return "none" if x is None else f"{x:.4f}"


def percent(x: float) -> str:
    return f"{100 * x:.2f}%"


def default_over_bound(cert: dict[str, Any]) -> float | None:
    """The seed (default) run's objective over the proven bound: the fraction of the optimum the
    default run is proven to reach at least. None where it means nothing: no bound (no grasp can
    count), a bound <= 0, or a seed run with no feasible grasp or a negative theta."""
    ub, seed = cert["upper_bound"], cert["seed_best"]
    if ub is None or ub <= 0 or seed is None or seed < 0:
        return None
    return seed / ub


def status(cert: dict[str, Any]) -> str:
    """What is proven, in a few words (the report's verdict and `graspkit certify`'s summary line)."""
    if cert["upper_bound"] is None:
        return "proven: no grasp of the space can count"
    if cert["exhausted"]:
        return "proven optimal"
    if cert["proven_optimal"]:
        return f"proven within {100 * cert['requested_gap']:g}% of the optimum"
    return "NOT proven"


def verdict(cert: dict[str, Any]) -> str:
    """Proven or not, and why the branch and bound stopped."""
    return f"{status(cert)} ({STOPPED.get(cert['stopped'], cert['stopped'])})"


def ratio_text(cert: dict[str, Any]) -> str:
    """'default run / bound' in words."""
    ratio = default_over_bound(cert)
    if ratio is not None:
        return f"{ratio:.4f} (the default run reaches at least {100 * ratio:.1f}% of the optimum)"
    if cert["upper_bound"] is None:
        return "- (no grasp can count)"
    if cert["upper_bound"] <= 0:
        return "- (the bound is not positive)"
    return "- (the default run met no grasp that counts)" if cert["seed_best"] is None else "- (negative theta)"


class Row(NamedTuple):
    """One line of the certificate: a label, its text, and the number it shows (for machines)."""

    label: str
    text: str
    number: float | None = None


def rows(cert: dict[str, Any]) -> list[Row]:
    """The certificate's lines, in the order the report's section lists them."""
    gap = f"{percent(cert['gap'])} (requested at most {100 * cert['requested_gap']:g}%)"
    ub = value(cert["upper_bound"]) if cert["upper_bound"] is not None else "none (no grasp of the space can count)"
    search = (
        f"{cert['nodes']} nodes bounded, {cert['open_nodes']} open, {cert['leaves']} exact leaves, "
        f"{cert['seconds']:.1f} s"
    )
    return [
        Row("best grasp met", value(cert["best"]), cert["best"]),
        Row("proven upper bound", ub, cert["upper_bound"]),
        Row("gap", gap, cert["gap"]),
        Row("verdict", verdict(cert)),
        Row("search", search),
        Row("seed (default) run", value(cert["seed_best"]), cert["seed_best"]),
        Row("default run / bound", ratio_text(cert), default_over_bound(cert)),
        Row("objective bounded", f"{cert['objective']}: {cert['bounded']}"),
        Row("grasp space", cert["grasp_space"]),
        Row("relaxations", "; ".join(cert["relaxations"])),
    ]


def summary(cert: dict[str, Any]) -> str:
    """The certificate on one line (the report's grasp images, the viewer's panel)."""
    ub = "none" if cert["upper_bound"] is None else value(cert["upper_bound"])
    proven = "proven" if cert["proven_optimal"] else "NOT proven"
    return f"certificate: best {value(cert['best'])}  bound {ub}  gap {percent(cert['gap'])}  {proven}"
