"""The table of measured figures (tests/figures.json) that tests assert against.

Each figure is one metric of one test case (``case``: e.g. ``direct_vs_cycles/cornell_spot``),
measured per Blender (``bpy-4.5``, ``blender-3.4``), with a margin and a bound:

- ``upper``: the test fails when value > measured + margin (an error: lower is better);
- ``lower``: fails when value < measured - margin;
- ``both``:  fails when |value - measured| > margin;
- ``report``: shown in the README, not asserted (say why in ``why``).

The margin and its reason (``why``) are written by hand and never changed by a recording.

Recording: with ``RSM_RECORD_FIGURES=1`` in the environment, ``check`` stores the value it is
given as the new measured figure, and tests/figures.json and README.md's figures block are
rewritten when the pytest session ends (conftest.py). A recorded value outside the bound of
the figure it replaces still fails its test, so that the run says which figures got worse; the
file is written all the same, and accepting the change is a reviewed edit (git diff) of it.
"""

import json
import os
import threading
import time

TESTS = os.path.dirname(os.path.abspath(__file__))
TABLE = os.path.join(TESTS, "figures.json")
RECORD = os.environ.get("RSM_RECORD_FIGURES", "") not in ("", "0")

_lock = threading.Lock()
_table = None
_recorded = {}   # (case, metric, blender_id) -> value, this session
_new = {}        # (case, metric) -> bound, of figures the table did not hold


def load():
    """The table as a dict (read once per process)."""
    global _table
    if _table is None:
        with open(TABLE) as f:
            _table = json.load(f)
    return _table


def figure(case, metric):
    """The table's entry of one metric of one case (KeyError names what is missing)."""
    cases = load()["cases"]
    if case not in cases:
        raise KeyError(f"tests/figures.json has no case {case!r}")
    metrics = cases[case]["metrics"]
    if metric not in metrics:
        raise KeyError(f"tests/figures.json: case {case!r} has no metric {metric!r}")
    return metrics[metric]


def bounds(case, metric, blender_id):
    """(low, high) the test allows, either side None when not bounded; None when the figure
    has not been measured for this Blender."""
    f = figure(case, metric)
    measured = f.get("measured", {}).get(blender_id)
    if measured is None:
        return None
    margin = float(f["margin"])
    kind = f["bound"]
    if kind == "upper":
        return None, measured + margin
    if kind == "lower":
        return measured - margin, None
    if kind == "both":
        return measured - margin, measured + margin
    if kind == "report":
        return None, None
    raise ValueError(f"tests/figures.json: {case}/{metric}: unknown bound {kind!r}")


def _describe(case, metric, blender_id, value, lo_hi):
    f = figure(case, metric)
    lo, hi = lo_hi
    allowed = (f"<= {hi:.5g}" if lo is None else f">= {lo:.5g}" if hi is None
               else f"in [{lo:.5g}, {hi:.5g}]")
    return (f"{case} {metric} [{blender_id}] = {value:.5g}, allowed {allowed} (measured "
            f"{f['measured'][blender_id]:.5g}, margin {f['margin']:.3g}: {f['why']})")


def check(case, metric, blender_id, value, note="", bound="upper"):
    """Assert value against the table (or record it); return the message of a failure, or
    '' when it passes. Callers assert on it: ``assert not msg, msg``.

    A case or metric the table does not hold (a new parametrization, say) fails; recording, it
    is written with ``bound`` and no margin, and fails until a margin and its reason are set by
    hand (test_figures.py fails on it as well)."""
    value = float(value)
    try:
        entry = figure(case, metric)
    except KeyError as missing:
        if not RECORD:
            return f"{missing.args[0]}; record it with RSM_RECORD_FIGURES=1, then set its margin"
        with _lock:
            _recorded[(case, metric, blender_id)] = value
            _new[(case, metric)] = bound
        return (f"{case} {metric} [{blender_id}] = {value:.5g} recorded as a new figure: set its "
                f"margin and why in tests/figures.json")
    if entry.get("margin") is None:
        if RECORD:
            with _lock:
                _recorded[(case, metric, blender_id)] = value
        return f"{case} {metric}: tests/figures.json has no margin for it yet: set it and why"
    if RECORD:
        with _lock:
            _recorded[(case, metric, blender_id)] = value
    lo_hi = bounds(case, metric, blender_id)
    if lo_hi is None:
        if RECORD:
            return ""
        return (f"{case} {metric} [{blender_id}] = {value:.5g} has no measured figure in "
                f"tests/figures.json; measure it with RSM_RECORD_FIGURES=1")
    lo, hi = lo_hi
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        msg = _describe(case, metric, blender_id, value, lo_hi)
        if RECORD:
            msg = "recorded, but outside the bound of the figure it replaces: " + msg
        return msg + (f"; {note}" if note else "")
    return ""


def recorded():
    return dict(_recorded)


def write_recorded(version_of=None):
    """Write this session's recorded values into tests/figures.json (margins untouched).
    Returns the list of (case, metric, blender_id, old, new) written."""
    if not _recorded:
        return []
    with open(TABLE) as f:
        table = json.load(f)  # the file as it is now, not the copy loaded at the start
    changes = []
    for (case, metric), bound in sorted(_new.items()):
        c = table["cases"].setdefault(case, {"title": "TODO", "test": "TODO", "metrics": {}})
        c["metrics"].setdefault(metric, {"bound": bound, "margin": None, "why": "",
                                         "measured": {}})
    for (case, metric, blender_id), value in sorted(_recorded.items()):
        entry = table["cases"][case]["metrics"][metric]
        old = entry.setdefault("measured", {}).get(blender_id)
        entry["measured"][blender_id] = float(f"{value:.8g}")  # 8 digits: ratios near 1 keep theirs
        changes.append((case, metric, blender_id, old, value))
    if version_of:
        for blender_id in sorted({k[2] for k in _recorded}):
            table.setdefault("recorded_with", {})[blender_id] = (
                f"{version_of(blender_id)}, {time.strftime('%Y-%m-%d')}")
    save(table)
    return changes


def save(table):
    text = json.dumps(table, indent=1, ensure_ascii=False) + "\n"
    tmp = TABLE + f".{os.getpid()}.tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, TABLE)
    global _table
    _table = table
