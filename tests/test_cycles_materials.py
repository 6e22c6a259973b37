"""The Principled BSDF against Cycles, in each Blender's own terms: its diffuse (Burley's with
its retro-reflection in 3.x, Lambert's in 4.x) in a Cornell box of one bounce, and its
specular highlights (GGX; each version's Fresnel, tint and energy compensation) on spheres
under a spot and a sun.

Thresholds are the measured figures of tests/figures.json plus their margins; each comparison
is a row of tests/out/report.html.
"""

import numpy as np
import pytest

import blender_harness as bh
import figure_table
import render_report

pytestmark = pytest.mark.blender

# Issue 13's target for the Principled Cornell box: the image's mean within 2 % of Cycles'.
PRINCIPLED_MEAN_TARGET = 0.02


def test_principled_cornell_vs_cycles(blender, cycles_reference, rsm):
    """scenes.py's Cornell box with every surface a Principled BSDF of roughness 1 and no
    specular, one bounce, against Cycles with max_bounces 1: mean (within the issue's 2 %, and
    within its measured figure), relative RMSE and the share of pixels off by more than 0.016
    in display value. The Diffuse BSDF box's mean ratio beside it shows what the Principled
    diffuse changes."""
    scene = "cornell_principled"
    ref = cycles_reference(blender, scene, bounces=1)
    r = rsm(blender, scene, indirect=True)
    lambert_ref = cycles_reference(blender, "cornell_spot", bounces=1)
    extra = {"cycles_principled_over_diffuse": float(np.mean(ref.rgb()) /
                                                     np.mean(lambert_ref.rgb()))}
    figures, failures = render_report.compare_with_cycles(
        "materials_vs_cycles/cornell_principled", bh.BLENDER_IDS[blender], r.image, ref.image,
        checks=("rel_rmse", "mean_ratio", "fail_share"), extra=extra)
    bh.record(f"principled_cornell_vs_cycles[{blender}]", version=r.version, **figures,
              rsm_s=r.seconds, cycles_s=ref.seconds,
              cycles_samples=bh.CYCLES_SAMPLES[(scene, 1)])
    assert not failures, "\n".join(failures)
    assert abs(figures["mean_ratio"] - 1.0) <= PRINCIPLED_MEAN_TARGET, (
        f"mean {figures['mean_ratio']:.4f} of Cycles', beyond the issue's "
        f"{PRINCIPLED_MEAN_TARGET:.0%}")


# Issue 13's target for the specular spheres, per sphere: |bias| and relative RMSE (the
# reference's noise taken out in quadrature).
SPHERE_BIAS_TARGET = 0.01
SPHERE_REL_RMSE_TARGET = 0.05
# The sphere grid of material_scenes.py: roughness by column, metallic by row (top: metal).
SPHERE_ROUGHNESS = (0.2, 0.5, 0.8)
SPHERE_METALLIC = (1.0, 0.0)
SPHERE_STEP, SPHERE_RADIUS = 2.2, 0.9
# The add-on's default camera samples (16): a roughness-0.2 metal's highlight, about two
# pixels wide, is integrated on the shading's denser grid (csrc/rsm_render.c, dense_tri).
SPHERE_SETTINGS = {"indirect": False}


def sphere_masks(shape, shrink=1.5):
    """{(metallic, roughness): bool (H, W)}: the pixels inside each sphere's disc, `shrink`
    pixels in from its silhouette (an orthographic camera 3 x SPHERE_STEP wide)."""
    h, w = shape[:2]
    yy, xx = np.mgrid[0:h, 0:w] + 0.5
    width = 3 * SPHERE_STEP
    masks = {}
    for row, metallic in enumerate(SPHERE_METALLIC):
        for col, roughness in enumerate(SPHERE_ROUGHNESS):
            cx = ((col - 1) * SPHERE_STEP + width / 2) / width * w
            cy = ((0.5 - row) * SPHERE_STEP + width / 2) / width * h
            masks[(metallic, roughness)] = (np.hypot(xx - cx, yy - cy)
                                            < SPHERE_RADIUS / width * w - shrink)
    return masks


@pytest.mark.parametrize("scene", ["spheres_spot", "spheres_sun"])
def test_principled_spheres_vs_cycles(blender, scene, cycles_reference, rsm):
    """Principled spheres of roughness 0.2, 0.5 and 0.8, metallic 0 and 1 (each version's
    default Specular, IOR, tint and distribution), direct light only, against Cycles with
    max_bounces 0: per sphere, the mean's bias and the relative RMSE with the reference's
    noise (two seeds) taken out."""
    ref = cycles_reference(blender, scene, bounces=0)
    ref1 = bh.render_result(blender, scene, "CYCLES", bh.RES, 0, seed=1)
    r = rsm(blender, scene, **SPHERE_SETTINGS)
    bid = bh.BLENDER_IDS[blender]
    failures, rows = [], {}
    for (metallic, roughness), m in sphere_masks(ref.image.shape).items():
        a, b, b1 = (img[..., :3][m].astype(np.float64) for img in (r.image, ref.image, ref1.image))
        bias = a.mean() / b.mean() - 1.0
        rmse = np.sqrt(((a - b) ** 2).mean()) / b.mean()
        noise = np.sqrt(((b1 - b) ** 2).mean()) / b.mean() / np.sqrt(2.0)
        rmse_out = float(np.sqrt(max(rmse ** 2 - noise ** 2, 0.0)))
        name = f"m{metallic:g}_r{roughness:g}"
        rows[name] = (bias, rmse_out)
        case = f"materials_vs_cycles/{scene}"
        for metric, value in ((f"bias_{name}", bias), (f"rel_rmse_{name}", rmse_out)):
            msg = figure_table.check(case, metric, bid, value)
            if msg:
                failures.append(msg)
        if abs(bias) > SPHERE_BIAS_TARGET or rmse_out > SPHERE_REL_RMSE_TARGET:
            failures.append(f"{scene} {name}: bias {bias:+.4f}, rel RMSE {rmse_out:.4f} (noise "
                            f"out) beyond the issue's {SPHERE_BIAS_TARGET:.0%} / "
                            f"{SPHERE_REL_RMSE_TARGET:.0%}")
    render_report.add(f"materials_vs_cycles/{scene} [{bid}]", r.image, ref.image,
                      {f"{k}_{w}": v for k, (b_, e_) in rows.items()
                       for w, v in (("bias", b_), ("rel_rmse", e_))}, failures)
    bh.record(f"principled_spheres_vs_cycles[{blender}-{scene}]", version=r.version,
              rsm_s=r.seconds, cycles_s=ref.seconds,
              **{f"{k}_{w}": v for k, (b_, e_) in rows.items()
                 for w, v in (("bias", b_), ("rel_rmse", e_))})
    assert not failures, "\n".join(failures)
