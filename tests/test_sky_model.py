"""The core's sky maps (csrc/rsm_sky.c) against Cycles' own Sky Texture, direction by direction,
in both Blenders: Cycles renders panoramas of the world alone (tests/blender/sky_panorama.py:
the Nishita sky at its defaults and with every setting moved, without its disc, the Nishita
disc, the Preetham sky), and each pixel is compared with the core's map at that pixel's
direction. The skies' rel RMSE and the disc's irradiance (what the disc adds, integrated over
the pixels near the sun, over what the core says it gives) are figures of tests/figures.json.
"""

import json
import math
import subprocess

import numpy as np
import pytest

import blender_harness as bh
import figure_table
from rsm_render import core

pytestmark = pytest.mark.blender

SCRIPT = bh.os.path.join(bh.TESTS, "blender", "sky_panorama.py")
NISHITA = dict(sun_elevation=math.radians(15.0), sun_rotation=0.0, sun_size=0.009512044,
               sun_intensity=1.0, altitude=0.0, air_density=1.0, dust_density=1.0,
               ozone_density=1.0, sun_disc=True)  # the node's defaults
MAP = (2048, 1024)  # texels 4 x smaller than the panorama's pixels: the lookup's own error is small


@pytest.fixture(scope="module")
def panoramas(tmp_path_factory):
    found = {}
    for blender in bh.BLENDERS:
        out = tmp_path_factory.mktemp("sky") / f"{blender}.npz"
        run = subprocess.run(bh.script_command(blender, SCRIPT, str(out)), capture_output=True,
                             text=True, timeout=900, cwd=bh.REPO)
        assert run.returncode == 0, (run.stdout + run.stderr)[-4000:]
        with np.load(out) as f:
            found[blender] = {k: f[k] for k in f.files}
    return found


def _core_map(settings, with_disc=None):
    if settings["sky_type"] == "PREETHAM":
        return core.sky_preetham_map(settings["sun_direction"], settings["turbidity"], *MAP), None
    params = dict(NISHITA, **{k: v for k, v in settings.items() if k in NISHITA})
    if with_disc is not None:
        params["sun_disc"] = with_disc
    return core.sky_map(params, *MAP)


def _lookup(pixels, d):
    h, w, _ = pixels.shape
    u = 0.5 - np.arctan2(d[..., 1], d[..., 0]) / (2 * math.pi)
    v = 0.5 + np.arcsin(np.clip(d[..., 2], -1, 1)) / math.pi
    return pixels[np.clip((v * h).astype(int), 0, h - 1), np.clip((u * w).astype(int), 0, w - 1)]


@pytest.mark.parametrize("sky", ["nishita", "nishita_settings", "preetham"])
def test_sky_matches_cycles(blender, panoramas, sky):
    p = panoramas[blender]
    d = p["directions"] / np.linalg.norm(p["directions"], axis=-1, keepdims=True)
    settings = json.loads(str(p["skies"]))[sky]
    mine = _lookup(_core_map(settings)[0], d).astype(np.float64)
    cycles = p[sky].astype(np.float64)
    err = math.sqrt(((mine - cycles) ** 2).mean() / (cycles ** 2).mean())
    bh.record(f"sky_model[{blender}-{sky}]", rel_rmse=err,
              mean_ratio=float(mine.mean() / cycles.mean()))
    msg = figure_table.check(f"sky_model/{sky}", "rel_rmse", bh.BLENDER_IDS[blender], err)
    assert not msg, msg


def test_sun_disc_irradiance_matches_cycles(blender, panoramas):
    p = panoramas[blender]
    d = p["directions"] / np.linalg.norm(p["directions"], axis=-1, keepdims=True)
    settings = json.loads(str(p["skies"]))["nishita_disc"]
    _, info = _core_map(settings)
    sun = np.array(info["sun_direction"])
    lat = np.arcsin(np.clip(d[..., 2], -1, 1))
    h, w = d.shape[:2]
    solid = np.cos(lat) * (2 * math.pi / w) * (math.pi / h)
    near = d @ sun > math.cos(math.radians(3.0))
    # What the disc adds: the render with it less the core's sky without it (which matches
    # Cycles' to test_sky_matches_cycles' figure).
    sky = _lookup(_core_map(settings, with_disc=False)[0], d)
    irradiance = ((p["nishita_disc"] - sky) * solid[..., None])[near].sum(axis=0)
    ratio = float(irradiance.sum() / np.sum(info["sun_irradiance"]))
    bh.record(f"sky_model[{blender}-disc]", cycles_irradiance=irradiance.tolist(),
              core_irradiance=list(info["sun_irradiance"]), ratio=ratio)
    msg = figure_table.check("sky_model/nishita_disc", "irradiance_ratio",
                             bh.BLENDER_IDS[blender], ratio, bound="both")
    assert not msg, msg
