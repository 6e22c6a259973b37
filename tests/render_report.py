"""Image comparison with OpenImageIO, and the render report (tests/out/report.html).

The comparison is the one Blender's own render tests make (``oiiotool ref new --fail 0.016
--failpercent 1``): both images to 8-bit display values (the Standard view transform the test
scenes use: the sRGB curve, clamped), then ``ImageBufAlgo.compare``; a pixel fails when one of
its channels differs by more than 0.016. What is asserted is the share of failing pixels,
against tests/figures.json.

Every comparison with Cycles adds one row to the report: the RSM image, the Cycles image and
their difference amplified 16x (as Blender's report does), as PNGs in tests/out/report/, with
the figures and what failed. The page is rewritten after each row, so a run that stops half
way still leaves a page; the first row of a pytest session starts a new page.
"""

import html
import os
import re
import threading

import figure_table
from rsm_render import metrics  # the add-on's figures (no bpy); on the path by setup.cfg

TESTS = os.path.dirname(os.path.abspath(__file__))
# RSM_REPORT_DIR puts the page elsewhere (tools/figures.py wrong-engines: one per wrong engine).
OUT_DIR = os.environ.get("RSM_REPORT_DIR") or os.path.join(TESTS, "out")
PAGE = os.path.join(OUT_DIR, "report.html")
IMAGES = os.path.join(OUT_DIR, "report")

FAIL_DIFF = metrics.FAIL_DIFF   # display value difference that makes a pixel fail
AMPLIFY = metrics.AMPLIFY       # the difference image's gain

_lock = threading.Lock()
_rows = []           # this session's rows, in order

display8 = metrics.display8


def fail_share(image, reference, fail=FAIL_DIFF):
    """(share of pixels that differ by more than ``fail`` in a display value, mean and max
    display difference), by ImageBufAlgo.compare on the 8-bit display images."""
    return metrics.fail_share(image, reference, fail, use_oiio=True)


def _slug(name):
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_")


def add(name, image, reference, figures, failures):
    """Add a row for one comparison; return the page's path with the row's anchor.

    figures: {label: value} shown beside the images; failures: the messages of the checks
    that failed ([] when the comparison passed), or None for a comparison whose test asserts
    other figures than the images' (passes, region sizes): the row shows its images only."""
    slug = _slug(name)
    a8, b8 = display8(image), display8(reference)
    diff = metrics.difference8(image, reference, AMPLIFY)
    with _lock:
        if not _rows:  # a new session: a new page and image folder
            os.makedirs(IMAGES, exist_ok=True)  # and OUT_DIR
            for f in os.listdir(IMAGES):
                if f.endswith(".png"):
                    os.remove(os.path.join(IMAGES, f))
        for suffix, pixels in (("rsm", a8), ("cycles", b8), ("diff", diff)):
            metrics.write_png(pixels, os.path.join(IMAGES, f"{slug}.{suffix}.png"))
        _rows[:] = [r for r in _rows if r["slug"] != slug]
        _rows.append(dict(slug=slug, name=name, figures=dict(figures),
                          failures=None if failures is None else list(failures)))
        _write_page()
    return f"{PAGE}#{slug}"


def _fmt(v):
    return f"{v:.5g}" if isinstance(v, float) else str(v)


def _write_page():
    n_fail = sum(1 for r in _rows if r["failures"])
    status_of = {True: "<span class='fail'>FAILED</span>", False: "<span class='ok'>passed</span>",
                 None: "images only: the test asserts other figures"}
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>rsm-render: RSM against "
        "Cycles</title><style>body{font-family:sans-serif;background:#222;color:#ddd}"
        "img{image-rendering:pixelated;width:256px;margin:2px}table{border-collapse:collapse}"
        "td{vertical-align:top;padding:6px;border-bottom:1px solid #444}.fail{color:#f66}"
        ".ok{color:#6c6}a{color:#8af}</style></head><body>",
        f"<h1>RSM against Cycles</h1><p>{len(_rows)} comparisons, {n_fail} failing. Each row: "
        f"RSM, Cycles, |RSM - Cycles| of 8-bit display values x {AMPLIFY:g}. A pixel fails the "
        f"OpenImageIO comparison when a channel differs by more than {FAIL_DIFF} (display "
        "value); thresholds are in tests/figures.json.</p><table>"]
    for r in _rows:
        status = status_of[None if r["failures"] is None else bool(r["failures"])]
        figs = "<br>".join(f"{html.escape(k)} = {html.escape(_fmt(v))}"
                           for k, v in r["figures"].items())
        fails = "".join(f"<p class='fail'>{html.escape(m)}</p>" for m in r["failures"] or ())
        imgs = "".join(
            f"<figure style='display:inline-block;margin:0'><img src='report/{r['slug']}."
            f"{s}.png' alt='{s}'><figcaption>{label}</figcaption></figure>"
            for s, label in (("rsm", "RSM"), ("cycles", "Cycles"),
                             ("diff", f"difference x {AMPLIFY:g}")))
        parts.append(f"<tr id='{r['slug']}'><td><b>{html.escape(r['name'])}</b><br>{status}"
                     f"<br>{figs}{fails}</td><td>{imgs}</td></tr>")
    parts.append("</table></body></html>\n")
    tmp = PAGE + f".{os.getpid()}.tmp"
    with open(tmp, "w") as f:
        f.write("".join(parts))
    os.replace(tmp, PAGE)


def compare_with_cycles(case, blender_id, image, reference, checks, extra=None):
    """Compare an RSM image with its Cycles reference: relative RMSE, mean ratio and the
    OpenImageIO failing share, each checked against tests/figures.json where ``checks`` names
    it; add the row to the report. Returns (figures, failure messages), every message naming
    the report's row.

    checks: the metrics of the case to assert, among 'rel_rmse', 'mean_ratio', 'fail_share';
    extra: more {metric: value} of the case to check (and show) beside them."""
    from blender_harness import mean_ratio, rel_rmse  # noqa: PLC0415 (no cycle at import)
    share, mean_err, max_err = fail_share(image, reference)
    figures = {"rel_rmse": rel_rmse(image, reference), "mean_ratio": mean_ratio(image, reference),
               "fail_share": share}
    figures.update(extra or {})
    failures = []
    for metric in list(checks) + list(extra or {}):
        msg = figure_table.check(case, metric, blender_id, figures[metric])
        if msg:
            failures.append(msg)
    shown = dict(figures, display_mean_diff=mean_err, display_max_diff=max_err)
    where = add(f"{case} [{blender_id}]", image, reference, shown, failures)
    return figures, [f"{m}; images: {where}" for m in failures]
