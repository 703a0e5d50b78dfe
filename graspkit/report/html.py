"""The report's index.html."""

from __future__ import annotations

import html
import json
from typing import Any

from graspkit.report.certificate import certificate_of, rows
from graspkit.report.document import Report

CAPTIONS = {
    "grasp": "The grasp: contact markers, inward normals (arrows) and friction cones.",
    "path": "Search path: each contact's track through the levels, on the original mesh (cf. Fig. 12).",
    "hierarchy": "The hierarchy: every level with its face count and its contacts (cf. Fig. 1).",
    "landscape": "Objective landscape: theta as contact 1 moves over every face, the others fixed (cf. Fig. 2).",
    "objective": "theta and Q at the end of each level.",
    "evaluations": "Exact quality evaluations per level.",
    "steps": "Hill-climbing steps per level.",
}


def certificate_section(doc: dict[str, Any]) -> str:
    """The "Certificate" section of a certified result (`graspkit certify`); "" for any other.

    Each number's cell carries the exact value in ``data-value`` (the text shows 4 decimals)."""
    cert = certificate_of(doc)
    if cert is None:
        return ""
    e = html.escape
    cells = []
    for row in rows(cert):
        data = "" if row.number is None else f' data-value="{row.number!r}"'
        key = row.label.replace(" ", "-").replace("/", "over").replace("(", "").replace(")", "")
        cells.append(f'<tr id="cert-{e(key)}"><th>{e(row.label)}</th><td{data}>{e(row.text)}</td></tr>')
    return (
        '<h2 id="certificate">Certificate</h2>\n<p>A proven upper bound on the best grasp the mesh admits '
        "(<code>graspkit certify</code>, a branch and bound seeded by the default run).</p>\n"
        f'<table class="certificate">{"".join(cells)}</table>\n'
    )


def index_html(doc: dict[str, Any], report: Report) -> str:
    """A self-contained page with the figures, the grasp, its certificate if any and the run's parameters."""
    e = html.escape
    g = doc["grasp"]
    rows = "".join(f"<tr><th>{e(str(k))}</th><td>{e(json.dumps(v))}</td></tr>" for k, v in doc["params"].items())
    grasp_rows = "".join(
        f"<tr><th>{e(k)}</th><td>{e(json.dumps(g[k]))}</td></tr>"
        for k in ("faces", "quality", "reachability", "objective", "force_closed", "reachable")
        if k in g
    )
    figs = []
    for name in report.files:
        if not name.endswith(".png"):
            continue
        caption = CAPTIONS.get(name.split("_")[0].removesuffix(".png"), "")
        figs.append(
            f'<figure><img src="{e(name)}" alt="{e(name)}"><figcaption>{e(name)}: {e(caption)}</figcaption></figure>'
        )
    note = (
        f"<p class=warn>{e(report.missing)}</p>"
        if report.missing
        else f"<p>3D images rendered off-screen with the <b>{e(str(report.renderer))}</b> renderer.</p>"
    )
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>graspkit report: {e(doc["mesh"]["path"])}</title>
<style>body{{font-family:sans-serif;margin:1.5em;color:#222}} figure{{display:inline-block;margin:.5em;vertical-align:top}}
img{{max-width:100%;border:1px solid #ccc}} figcaption{{font-size:.9em;max-width:40em}} table{{border-collapse:collapse}}
th,td{{border:1px solid #ccc;padding:.2em .6em;text-align:left}} .warn{{color:#a00;font-weight:bold}}</style></head>
<body><h1>graspkit report</h1>
<p>Mesh <code>{e(doc["mesh"]["path"])}</code>, faces per level {e(json.dumps(doc["mesh"].get("faces_per_level")))},
{len(doc["runs"])} run(s), {e(str(doc.get("evaluations", "?")))} evaluations.</p>
{note}
<h2>Best grasp</h2><table>{grasp_rows}</table>
{certificate_section(doc)}<h2>Figures</h2>
{"".join(figs)}
<h2>Parameters</h2><table>{rows}</table>
</body></html>
"""
