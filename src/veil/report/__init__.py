"""The HTML report behind ``veil report`` and ``veil demo`` (SPEC §6).

:func:`build_report` regenerates the thesis's figures and tables from the library itself and
writes them as a static folder that any browser opens offline::

    DIR/index.html        one page, inline CSS, no script, relative links only
    DIR/assets/*.png      figures (matplotlib, Agg) and image panels
    DIR/assets/*.csv      the numbers behind each figure and table
    DIR/report.json       machine-readable summary: sections, timings, failures

The page is a list of independent sections (APSF profiles against the Monte Carlo oracle,
the media gallery, restorations beside the dark channel prior, two-image estimation, the
invariance report, timings). Each section renders from the public API only; a section
whose module is missing, or whose computation fails, is replaced by a visible
"section unavailable: <reason>" note and a :class:`ReportWarning` — the rest of the
report is still written. Inputs that cannot be read are listed, one line each, and the
report is written for the others.

What the report is *not*: a benchmark. The sizes are small so that the whole run takes a
couple of minutes (``quick=True``: seconds); every number on the page is measured on the
images and sizes stated next to it, on whatever machine ran the report.

Warnings
--------
Choices the page states next to the results, because they shape them:

- images are resized to 256 px (96 px in quick mode) and the APSF's pixel angle follows
  from the camera (the motorcycle's ``1/f_x``) or an assumed 50° field of view;
- images without a depth map get a synthetic ramp (3 m at the bottom to 12 m at the top);
- atmospheric presets are shown with the scene's depth scaled to a median of 100 m (their
  extinction is invisible over a few metres); water, glass and lens at the image's depth;
- quick mode uses so few photons and queries that APSF distances sit near the oracle's
  noise floor and top-1 accuracies move in steps of 1/5: use it to preview, not to conclude;
- user images "as given" have no ground truth: their restorations are for the eye only.
"""

from __future__ import annotations

from ._build import SECTIONS, build_report
from ._context import ATMOSPHERE_DISTANCE as ATMOSPHERE_DISTANCE
from ._context import FIELD_OF_VIEW as FIELD_OF_VIEW
from ._context import ReportResult, ReportWarning, SectionResult
from ._inputs import MIN_SIDE as MIN_SIDE
from ._inputs import QUICK_WORK_SIZE as QUICK_WORK_SIZE
from ._inputs import SYNTHETIC_DEPTH as SYNTHETIC_DEPTH
from ._inputs import WORK_SIZE as WORK_SIZE

__all__ = [
    "SECTIONS",
    "ReportResult",
    "ReportWarning",
    "SectionResult",
    "build_report",
]
