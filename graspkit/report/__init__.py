"""Off-screen PNG reports of a result: the grasp, the search path, the hierarchy, the landscape, plots.

Figures (paper figure in brackets):

- grasp_1..3.png: the object with each contact's marker, inward normal and friction cone, from three
  viewpoints chosen so that every contact faces the camera unoccluded in at least one of them;
- path_1..2.png: each contact's track through the levels, drawn on the original mesh (Fig. 12);
- hierarchy.png: every level side by side with its face count and its contacts (Fig. 1);
- landscape_1..2.png: level-0 faces coloured by theta while contact 1 visits every face and the
  others stay put (Fig. 2), with a colour legend;
- objective.png, evaluations.png, steps.png: matplotlib plots per level;
- index.html showing all of them with the run's parameters, and for a certified result
  (`graspkit certify`) its certificate: the proven bound, the gap and what is bounded.

Every 3D image is exactly width x height pixels and its `Camera` is kept in `Report.cameras`, so
a test (or a person) can check where a 3D point lands in the picture.

The package: `document` (the checked result, its rebuilt hierarchy, `Report`), `certificate`
(a certified result's certificate in words), `views`
(cameras that show every contact), `figures` (the 3D scenes and their labels), `plots`
(matplotlib), `html` (index.html) and `publish` (written whole or not at all).
"""

from graspkit.report.certificate import certificate_of
from graspkit.report.document import Report, final_faces, load_result, rebuild, searched_run
from graspkit.report.figures import (
    MARKER,
    OBJECT_GREY,
    PALETTE,
    build_jobs,
    contact_color,
    contact_glyphs,
    landscape,
    object_geometry,
    onto_surface,
    shade,
)
from graspkit.report.publish import check_out_dir, publish, remove_stale, write
from graspkit.report.views import camera_for, fibonacci_directions, occluded

__all__ = [
    "MARKER",
    "OBJECT_GREY",
    "PALETTE",
    "Report",
    "build_jobs",
    "camera_for",
    "certificate_of",
    "check_out_dir",
    "contact_color",
    "contact_glyphs",
    "fibonacci_directions",
    "final_faces",
    "landscape",
    "load_result",
    "object_geometry",
    "occluded",
    "onto_surface",
    "publish",
    "rebuild",
    "remove_stale",
    "searched_run",
    "shade",
    "write",
]
