"""Shading normals and alpha against Cycles (relief_scenes.py), direct light, 256 x 256, in
each Blender's own terms: tiles and a sphere with a generated tangent-space normal map (Diffuse
and Principled BSDFs, turned and mirrored UVs, Strength 0.5), tiles with a Bump (one inverted,
one at Strength 0.5), and alpha-masked cards (an image's alpha through a Transparent mix, a
Principled Alpha of 0.5) casting patterned shadows on a floor.

Each scene is compared over the whole image: the mean's bias and the relative RMSE with the
reference's noise (two seeds) taken out in quadrature, against issue 13's targets (|bias| <= 1 %,
relative RMSE <= 5 %) and the measured figures of tests/figures.json.
"""

import numpy as np
import pytest

import blender_harness as bh
import figure_table
import render_report

pytestmark = pytest.mark.blender

BIAS_TARGET = 0.01
REL_RMSE_TARGET = 0.05


def compare(a, b, b1):
    """(bias of a's mean against b's, relative RMSE of a against b with b's noise, estimated
    from the second seed b1, taken out)."""
    a, b, b1 = (img[..., :3].astype(np.float64) for img in (a, b, b1))
    bias = a.mean() / b.mean() - 1.0
    rmse = np.sqrt(((a - b) ** 2).mean()) / b.mean()
    noise = np.sqrt(((b1 - b) ** 2).mean()) / b.mean() / np.sqrt(2.0)
    return float(bias), float(np.sqrt(max(rmse ** 2 - noise ** 2, 0.0))), float(noise)


@pytest.mark.parametrize("scene", ["relief_normal", "relief_bump", "relief_alpha"])
def test_relief_vs_cycles(blender, scene, cycles_reference, rsm):
    ref = cycles_reference(blender, scene, bounces=0)
    ref1 = bh.render_result(blender, scene, "CYCLES", bh.RES, 0, seed=1)
    r = rsm(blender, scene, indirect=False)
    bid = bh.BLENDER_IDS[blender]
    bias, rel_rmse, noise = compare(r.image, ref.image, ref1.image)
    case = f"relief_vs_cycles/{scene}"
    failures = [msg for msg in (figure_table.check(case, "bias", bid, bias, bound="both"),
                                figure_table.check(case, "rel_rmse", bid, rel_rmse)) if msg]
    if abs(bias) > BIAS_TARGET or rel_rmse > REL_RMSE_TARGET:
        failures.append(f"{scene}: bias {bias:+.4f}, rel RMSE {rel_rmse:.4f} (noise {noise:.4f} "
                        f"out) beyond the issue's {BIAS_TARGET:.0%} / {REL_RMSE_TARGET:.0%}")
    render_report.add(f"{case} [{bid}]", r.image, ref.image,
                      {"bias": bias, "rel_rmse": rel_rmse, "reference_noise": noise}, failures)
    bh.record(f"relief_vs_cycles[{blender}-{scene}]", version=r.version, bias=bias,
              rel_rmse=rel_rmse, reference_noise=noise, rsm_s=r.seconds, cycles_s=ref.seconds)
    assert not failures, "\n".join(failures)
