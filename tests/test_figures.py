"""The table of measured figures (tests/figures.json) is whole, and README.md's figures block is
generated from it (no Blender: reads files only)."""

import os
import sys

import figure_table

TOOLS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tools")
sys.path.insert(0, TOOLS)

import figures  # noqa: E402  (tools/figures.py)

BLENDER_IDS = ("bpy-4.5", "blender-3.4")


def test_readme_block_is_generated_from_the_table():
    assert figures.write_readme(check=True), (
        "README.md's figures block differs from tests/figures.json: "
        "run .venv/bin/python tools/figures.py readme")


def test_every_asserted_figure_has_a_measurement_a_margin_and_a_reason():
    for key, case in figure_table.load()["cases"].items():
        test_file = case["test"].split("::")[0]
        assert os.path.exists(os.path.join(os.path.dirname(TOOLS), test_file)), key
        ids = ("core",) if key.startswith("core/") else BLENDER_IDS
        for metric, entry in case["metrics"].items():
            assert entry["bound"] in ("upper", "lower", "both", "report"), (key, metric)
            assert len(entry["why"]) > 20, f"{key} {metric}: say why the margin is what it is"
            for bid in ids:
                assert isinstance(entry["measured"].get(bid), float), f"{key} {metric} {bid}"
            if entry["bound"] != "report":
                assert isinstance(entry["margin"], float) and entry["margin"] > 0, (key, metric)


def test_check_bounds_both_sides():
    lo, hi = figure_table.bounds("direct_vs_cycles/cornell_point", "mean_ratio", "bpy-4.5")
    m = figure_table.figure("direct_vs_cycles/cornell_point", "mean_ratio")
    assert lo < m["measured"]["bpy-4.5"] < hi
    if not figure_table.RECORD:
        assert figure_table.check("direct_vs_cycles/cornell_point", "mean_ratio", "bpy-4.5",
                                  hi + 1e-6)
        assert figure_table.check("direct_vs_cycles/cornell_point", "mean_ratio", "bpy-4.5",
                                  lo - 1e-6)
        assert not figure_table.check("direct_vs_cycles/cornell_point", "mean_ratio",
                                      "bpy-4.5", m["measured"]["bpy-4.5"])


def test_a_new_figure_is_recorded_without_a_margin(monkeypatch):
    monkeypatch.setattr(figure_table, "_recorded", {})
    monkeypatch.setattr(figure_table, "_new", {})
    monkeypatch.setattr(figure_table, "RECORD", False)
    assert "record it" in figure_table.check("core/no_such_case", "x", "core", 1.0)
    monkeypatch.setattr(figure_table, "RECORD", True)
    msg = figure_table.check("core/no_such_case", "x", "core", 1.0, bound="lower")
    assert "set its margin" in msg
    assert figure_table._new == {("core/no_such_case", "x"): "lower"}
    assert figure_table._recorded == {("core/no_such_case", "x", "core"): 1.0}
