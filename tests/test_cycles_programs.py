"""Material programs against Cycles: program_scenes.py's twelve tiles of node-chain materials
(image textures through Mapping, Mix, Hue/Saturation, ColorRamp, Invert, Gamma,
Bright/Contrast, Math, Separate/Combine, Checker and Gradient, on UV, Generated and Object
coordinates) in a hard sun, direct light only, in each Blender's own nodes (3.x MixRGB and
Separate/Combine RGB, 4.x Mix and Separate/Combine Color).

Per tile: the mean's bias and the relative RMSE with the reference's noise (two seeds) taken
out, against issue 13's targets and the measured figures of tests/figures.json (the worst tile
of each); each comparison is a row of tests/out/report.html.
"""

import numpy as np
import pytest

import blender_harness as bh
import figure_table
import render_report

pytestmark = pytest.mark.blender

# Issue 13's target, per material: |bias| and relative RMSE (the reference's noise out).
BIAS_TARGET = 0.01
REL_RMSE_TARGET = 0.05
# program_scenes.py's grid: COLUMNS x ROWS tiles of TILE m, GAP apart, the camera WIDTH m wide.
COLUMNS, ROWS, TILE, GAP = 4, 3, 1.0, 0.15
WIDTH = COLUMNS * TILE + (COLUMNS + 1) * GAP
SETTINGS = {"indirect": False}
# The scenes compared: the node materials, and their relief variant (normal maps on every other
# tile, an alpha-masked card casting a patterned shadow).
SCENES = ["node_materials", "node_materials_relief"]


def tile_masks(shape, shrink=2.0):
    """[bool (H, W)] per tile in material order (left to right, top row first), `shrink`
    pixels in from its edges; image rows bottom to top."""
    h, w = shape[:2]
    yy, xx = np.mgrid[0:h, 0:w] + 0.5
    masks = []
    for i in range(COLUMNS * ROWS):
        col, row = i % COLUMNS, i // COLUMNS
        cx = (col - (COLUMNS - 1) / 2) * (TILE + GAP)
        cz = ((ROWS - 1) / 2 - row) * (TILE + GAP)
        half = TILE / 2 / WIDTH * w - shrink
        px, py = (cx / WIDTH + 0.5) * w, (cz / WIDTH + 0.5) * h
        masks.append((np.abs(xx - px) < half) & (np.abs(yy - py) < half))
    return masks


@pytest.mark.parametrize("scene", SCENES)
def test_node_materials_vs_cycles(blender, scene, cycles_reference, rsm):
    """Each tile's bias and relative RMSE (noise out) within the issue's 1 % and 5 %, the
    worst of each within its measured figure."""
    ref = cycles_reference(blender, scene, bounces=0)
    ref1 = bh.render_result(blender, scene, "CYCLES", bh.RES, 0, seed=1)
    r = rsm(blender, scene, **SETTINGS)
    bid = bh.BLENDER_IDS[blender]
    failures, rows = [], {}
    for i, m in enumerate(tile_masks(ref.image.shape)):
        a, b, b1 = (img[..., :3][m].astype(np.float64) for img in (r.image, ref.image, ref1.image))
        bias = a.mean() / b.mean() - 1.0
        rmse = np.sqrt(((a - b) ** 2).mean()) / b.mean()
        noise = np.sqrt(((b1 - b) ** 2).mean()) / b.mean() / np.sqrt(2.0)
        rows[f"tile{i}"] = (bias, float(np.sqrt(max(rmse ** 2 - noise ** 2, 0.0))))
        if abs(bias) > BIAS_TARGET or rows[f"tile{i}"][1] > REL_RMSE_TARGET:
            failures.append(f"{scene} tile {i}: bias {bias:+.4f}, rel RMSE "
                            f"{rows[f'tile{i}'][1]:.4f} (noise out) beyond the issue's {BIAS_TARGET:.0%} / "
                            f"{REL_RMSE_TARGET:.0%}")
    worst_bias = max(abs(b_) for b_, _ in rows.values())
    worst_rmse = max(e_ for _, e_ in rows.values())
    case = f"programs_vs_cycles/{scene}"
    for metric, value in (("worst_abs_bias", worst_bias), ("worst_rel_rmse", worst_rmse)):
        msg = figure_table.check(case, metric, bid, value)
        if msg:
            failures.append(msg)
    figures = {f"{k}_{w}": v for k, (b_, e_) in rows.items()
               for w, v in (("bias", b_), ("rel_rmse", e_))}
    render_report.add(f"{case} [{bid}]", r.image, ref.image, figures, failures)
    bh.record(f"{scene}_vs_cycles[{blender}]", version=r.version, rsm_s=r.seconds,
              cycles_s=ref.seconds, worst_abs_bias=worst_bias, worst_rel_rmse=worst_rmse,
              **figures)
    assert not failures, "\n".join(failures)
