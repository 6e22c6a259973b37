"""Accuracy against time: RSM settings and its peers against a Cycles reference.

    .venv/bin/python bench/accuracy_vs_time.py                       (the bpy module)
    blender -b --factory-startup --python bench/accuracy_vs_time.py -- [options]

At 256 x 256 (--res) it measures three kinds of case, each against a Cycles reference of its
own (two seeds of many samples, averaged; cached in bench/out/cache with the settings in the
file name), with as many diffuse bounces in the reference as the case renders:

- **sweep** (``cornell_box``, the bundled examples/cornell_box.blend, and ``sun_room`` from
  tests/blender/scenes.py), one diffuse bounce: a sweep of RSM settings (camera samples, gather
  samples, map size, interpolation on/off and its step, radius, visibility), raw Cycles at
  each sample count, Cycles with OpenImageDenoise at each sample count in two qualities (Fast:
  denoising_quality FAST, prefilter FAST; High: HIGH, prefilter ACCURATE) and EEVEE Next with
  ray-traced GI (Blender 4.2+; its image only: here it renders in software GL, so its time is
  no measure of EEVEE on a GPU). The presets and the README figure come from these.
- **bounces** (issue 14: ``cornell_spot`` and ``sun_room`` of tests/blender/scenes.py at 1, 2
  and 4 bounces): RSM's default settings with scene.rsm.bounces = N against Cycles with N
  diffuse bounces, raw Cycles at N bounces as the peer. A bounce count that a sweep case
  already renders (the sun room at 1) is taken from it. To keep the study's time down on this
  2-core machine (the summary's first line says how long a run took, and how much of it went
  to references) these cases measure RSM at its defaults only, raw Cycles up to 128 spp,
  against references of 2 x 512 spp (their noise is taken out as everywhere; the sweep's are
  2 x 2048).
- **light** (issue 15: ``world_hdri``, Suzanne under a sky map with a sun, and
  ``cornell_emitter``, the Cornell box lit only by its ceiling quad, from
  tests/blender/world_scenes.py) at --light-bounces diffuse bounces (default 0, their direct
  light, as the study's committed runs measured it; 1 adds their bounce): RSM at its
  defaults and a few camera and world/emitter sample counts, raw and denoised Cycles, EEVEE;
  and (issue 19) ``cornell_many_400``, the Cornell room lit by 400 point lights
  (tests/blender/many_light_scenes.py), at one bounce: RSM at its defaults and other camera
  sample counts, raw and denoised Cycles (no EEVEE).

Every render is timed in this one Blender process as an artist waits for it (the time of
``bpy.ops.render.render``: export to pixels, median of --repeat runs after one warm-up render;
EEVEE renders once) and compared with the reference: relative RMSE, mean bias, and display
errors on the sRGB image as shown with the Standard view: sRGB RMSE, FLIP (flip-evaluator,
LDR) and the share of pixels whose 8-bit display value is off by more than 0.016 in a channel
(Blender's render tests' measure), all from addon/rsm_render/metrics.py.

The reference has noise of its own, measured from its two seeds. It adds to every measured
relative RMSE in quadrature, so the relative RMSEs plotted and compared are corrected for it,
sqrt(measured^2 - noise^2); the CSV has both. The display errors are as measured (the CSV has
the same figures between the reference's two seeds, as a floor).

Writes into --out (bench/out): accuracy.csv, accuracy_<case>.png and accuracy_<case>.md,
accuracy_summary.md (per case RSM's default against the fastest denoised Cycles at equal
error, by relative RMSE and by FLIP; the bounce axis) and summary.txt, and prints the summary.
With the cornell_box case it also writes the quality presets the addon offers
(addon/rsm_render/presets.json, picked from the Pareto front of the RSM settings), the README
figure (bench/accuracy_cornell.png) and the README table between its markers (the summary and
the Cornell box's table); --smoke writes those into --out instead.

A peers run (issue 16: ``--sweep peers --axis sweep --res 256 1920x1080``) measures RSM's
defaults and three cheaper settings against raw and denoised Cycles at each resolution given
(each with references of its own; a non-square case's id ends in _WxH); it writes the README's
peers block and every case's figure into bench/peers, and no presets.

The renders need Blender; the analysis needs numpy, flip-evaluator and matplotlib (the
venv's). Under Blender 3.4, whose Python lacks the last two, the renders are saved in --out
and the analysis runs in .venv/bin/python (``--analyse DIR`` does only that part). Debian's
3.4 has no OpenImageDenoise and no EEVEE Next: there those peers are left out, and said so.
"""

import argparse
import csv
import hashlib
import json
import math
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
ADDON_DIR = os.path.join(REPO, "addon")
if ADDON_DIR not in sys.path:
    sys.path.insert(0, ADDON_DIR)

from rsm_render import compare, metrics  # noqa: E402 (needs the path above; no bpy)
TESTS_BLENDER = os.path.join(REPO, "tests", "blender")
EXAMPLE_BLEND = os.path.join(REPO, "examples", "cornell_box.blend")
DEFAULT_OUT = os.path.join(HERE, "out")
PRESETS_JSON = os.path.join(ADDON_DIR, "rsm_render", "presets.json")
README = os.path.join(REPO, "README.md")
README_FIGURE = os.path.join(HERE, "accuracy_cornell.png")
README_BEGIN = "<!-- accuracy-table: written by bench/accuracy_vs_time.py -->"
README_END = "<!-- accuracy-table end -->"
# A peers run (--sweep peers: RSM's default and a few cheaper settings against raw and
# denoised Cycles, at 256 x 256 and 1920 x 1080) has a README block and figures of its own.
README_PEERS = ("<!-- peers-table: written by bench/accuracy_vs_time.py --sweep peers -->",
                "<!-- peers-table end -->")
PEERS_FIGURES = os.path.join(HERE, "peers")
PRESET_SCENE = "cornell_box"

# The RSM settings a point of the sweep sets (names of scene.rsm and of the core's settings).
RSM_KEYS = ("aa_samples", "samples", "map_size", "interpolation", "interp_step", "radius",
            "visibility", "visibility_rays")
# The settings a quality preset sets (addon/rsm_render/presets.py KEYS): presets keep the
# default visibility, since these scenes cannot show how far light leaks elsewhere without it.
PRESET_KEYS = RSM_KEYS[:6]
# scene.rsm enum identifiers of the core's integer settings.
VISIBILITY_NAMES = {0: "NONE", 1: "SAMPLED", 2: "ALL"}
# Stage labels of the engine's stats line (engine.stats_line), in order.
STAGES = ("Export", "Raster", "Shadow", "RSM", "Rays", "Bounces", "Gather", "Interpolation",
          "World", "Emitters", "Shade", "Hand-back")
_STAGE_RE = re.compile(r"(" + "|".join(re.escape(s) for s in STAGES) + r") ([0-9.]+)s")

CYCLES_SPP = (1, 2, 4, 8, 16, 32, 64, 128, 256, 512)
# Denoised Cycles: from 128 spp on it is far below every RSM setting's error on these scenes,
# and each count costs as much as raw Cycles' does.
DENOISE_SPP = (1, 2, 4, 8, 16, 32, 64, 128)
# (name, denoising_quality, denoising_prefilter): the two ends Blender 4.1+ offers (BALANCED
# lies between). Blender 4.0 has the prefilter only; Debian's 3.4 has no OpenImageDenoise.
DENOISERS = (("fast", "FAST", "FAST"), ("high", "HIGH", "ACCURATE"))
DENOISER_LABELS = {"fast": "Cycles + OIDN Fast", "high": "Cycles + OIDN High"}
EEVEE_ENGINE = "BLENDER_EEVEE_NEXT"  # 4.2 to 4.5 (EEVEE Next); none in 3.4
EEVEE_SAMPLES = 16
REF_SAMPLES = 2048
# The bounce and light cases' references (2 seeds each). The sweep's 2048-spp references took
# 190-220 s each here (one bounce, the machine busy): at 2 x 1024 the bounce axis's five
# references would take about 25 minutes; at 512 their noise (2-3 % at 4 bounces, taken out
# like every reference's) stays under RSM's error.
AXIS_REF_SAMPLES = 512
REF_SEEDS = (1, 2)     # never the sweep's seed: a reference sharing its sample sequence with a
SWEEP_SEED = 0         # sweep render would make that render's error look smaller
SCENES = ("cornell_box", "sun_room")
BOUNCE_SCENES = ("cornell_spot", "sun_room")
BOUNCE_COUNTS = (1, 2, 4)
BOUNCE_SPP = (1, 2, 4, 8, 16, 32, 64, 128)
LIGHT_SCENES = ("world_hdri", "cornell_emitter")
# Light cases lit by many lamps (issue 19: tests/blender/many_light_scenes.py), at one bounce as
# that issue compares them; their RSM settings vary the camera samples only (each camera
# surface draws its own lights and shadow rays), and EEVEE is left out (software GL with 400
# lights only measures the software GL).
MANY_SCENES = ("cornell_many_400",)
MANY_BOUNCES = 1
LIGHT_BOUNCES = 0  # their direct light (--light-bounces 1: their bounce too, issue 15's)
AXES = ("sweep", "bounces", "light")
# RSM settings the light cases vary besides the camera samples (names of scene.rsm).
LIGHT_KEYS = ("world_samples", "emitter_samples")

# Preset picking on the Pareto front (see pick_presets).
PRESET_RULES = (
    ("DRAFT", "Draft", 1.5),     # the fastest setting within 1.5x the default's error
    ("MEDIUM", "Medium", 1.0),   # the fastest setting at least as accurate as the default
    ("HIGH", "High", None),      # the fastest setting that closes 80 % of the gap from the
)                                # default's error to the lowest error any setting reached
HIGH_GAP_CLOSED = 0.8


# ============================================================================ pure functions
# (no Blender: the tests call these on synthetic data)

# The figures (addon/rsm_render/metrics.py): one implementation with the tests and the
# comparison command.
srgb = metrics.srgb
rel_rmse = metrics.rel_rmse
mean_bias = metrics.mean_bias
flip_error = metrics.flip_error


def srgb_rmse(image, reference):
    """RMSE of the sRGB display values (0..1, the Standard view, clamped) over the pixels and
    the three channels: an error as the eye is shown it, where dark regions count as much as
    bright ones."""
    a = srgb(np.asarray(image, dtype=np.float64)[..., :3])
    b = srgb(np.asarray(reference, dtype=np.float64)[..., :3])
    return float(np.sqrt(np.mean((a - b) ** 2)))


def display_share(image, reference):
    """Share of pixels off by more than metrics.FAIL_DIFF in 8-bit display value (by numpy:
    the count OpenImageIO's compare makes, tests/test_metrics.py; without its import)."""
    return metrics.fail_share(image, reference, use_oiio=False)[0]


def corrected(error, noise):
    """An error measured against a reference of rel RMSE ``noise``, with that noise taken out
    (independent errors add in quadrature); never below 0."""
    return math.sqrt(max(error * error - noise * noise, 0.0))


def pareto_front(points):
    """Indices of the points (time, error) that no other point beats in both, by time.

    A point is on the front when every faster-or-equal point has a larger error.
    """
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, best = [], math.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def pick_presets(points, default_error, rules=PRESET_RULES, high_gap=HIGH_GAP_CLOSED):
    """{identifier: index into points} of the quality presets, each a point of the front.

    Each preset is the fastest front point whose error is at most a target: Draft 1.5x the
    default settings' error, Medium the default's error, High the default's error less ``high_gap``
    of the way down to the lowest error on the front. A preset that would be the same point
    as the one before it is left out.
    """
    front = pareto_front(points)
    lowest = min(points[i][1] for i in front)
    picks, used = {}, set()
    for ident, _name, factor in rules:
        if factor is None:
            target = default_error - high_gap * (default_error - lowest)
        else:
            target = factor * default_error
        fits = [i for i in front if points[i][1] <= target * (1 + 1e-12)]
        choice = fits[0] if fits else front[-1]  # front is by time: the first is the fastest
        if choice not in used:
            picks[ident] = choice
            used.add(choice)
    return picks


def _monotone(times, errors):
    """Cycles' curve by sample count as (time, best error so far): more samples never do
    worse than fewer (a noisy point above an earlier one is replaced by the earlier error).
    An error of 0 (below the reference's noise, which is taken out) counts as 1e-12, so that
    the curve has a logarithm."""
    pts = sorted(zip(times, errors))
    out, best = [], math.inf
    for t, e in pts:
        best = min(best, max(e, 1e-12))
        out.append((t, best))
    return out


def time_at_error(times, errors, error):
    """(seconds, how) Cycles needs for ``error``, interpolated on its curve in log-log.

    how: 'interpolated'; 'extrapolated' (below Cycles' lowest measured error: extended from
    the last point as error ~ time^-1/2, Monte Carlo noise); 'at most' (Cycles' fastest point
    is already that accurate: the time is that point's).
    """
    curve = _monotone(times, errors)
    if error >= curve[0][1]:
        return curve[0][0], "at most"
    for (t0, e0), (t1, e1) in zip(curve, curve[1:]):
        if e1 <= error <= e0 and e1 < e0:
            f = (math.log(error) - math.log(e0)) / (math.log(e1) - math.log(e0))
            return math.exp(math.log(t0) + f * (math.log(t1) - math.log(t0))), "interpolated"
    t_last, e_last = curve[-1]
    if error <= 0.0:
        return math.inf, "extrapolated"
    return t_last * (e_last / error) ** 2, "extrapolated"


def error_at_time(times, errors, seconds):
    """(error, how) of Cycles given ``seconds``, interpolated on its curve in log-log.

    how: 'interpolated'; 'not reached' (faster than Cycles' fastest render: the error is that
    render's, which took longer); 'extrapolated' (beyond the slowest point, error ~ t^-1/2).
    """
    curve = _monotone(times, errors)
    if seconds <= curve[0][0]:
        return curve[0][1], "not reached"
    for (t0, e0), (t1, e1) in zip(curve, curve[1:]):
        if t0 <= seconds <= t1 and t1 > t0:
            f = (math.log(seconds) - math.log(t0)) / (math.log(t1) - math.log(t0))
            if e0 <= 0.0 or e1 <= 0.0:
                return min(e0, e1), "interpolated"
            return math.exp(math.log(e0) + f * (math.log(e1) - math.log(e0))), "interpolated"
    t_last, e_last = curve[-1]
    return e_last * math.sqrt(t_last / seconds), "extrapolated"


def parse_stats(line):
    """{'Export': s, 'Raster': s, ...} from the engine's stats line."""
    return {name: float(value) for name, value in _STAGE_RE.findall(line or "")}


def rsm_default(defaults):
    """The swept settings at the core's defaults."""
    return {k: defaults[k] for k in RSM_KEYS}


def rsm_sweep(defaults, smoke=False):
    """The RSM settings to measure: a grid over camera and gather samples, with and without
    interpolation; every other setting varied one at a time around the default; and map size
    crossed with samples.
    """
    d = rsm_default(defaults)
    if smoke:
        return [d, dict(d, aa_samples=2, samples=50, map_size=64)]
    points = [d]
    for aa in (1, 2, 4, 8, 16):
        for samples in (50, 100, 200, 400, 800, 1600):
            points.append(dict(d, aa_samples=aa, samples=samples))
            # Without interpolation every pixel gathers: the most costly corner (12-25 s a
            # render at 16 x 1600) is left out, where the measured front had flattened out.
            if samples <= (400 if aa >= 16 else 800):
                points.append(dict(d, aa_samples=aa, samples=samples, interpolation=0))
    for map_size in (32, 64, 128, 512, 1024):
        points.append(dict(d, map_size=map_size))
    for radius in (0.25, 0.5, 0.75, 1.25):
        points.append(dict(d, radius=radius))
    for step in (2, 8):
        points.append(dict(d, interp_step=step))
    # What visibility costs and buys: none (the paper's leaking bounce), fewer or more rays,
    # and a ray for every sample.
    for visibility in (0, 2):
        points.append(dict(d, visibility=visibility))
    for rays in (8, 16, 64):
        points.append(dict(d, visibility_rays=rays))
    for map_size in (64, 128, 512):
        for samples in (100, 400, 1600):
            for aa in (2, 8):
                points.append(dict(d, map_size=map_size, samples=samples, aa_samples=aa))
    unique, seen = [], set()
    for p in points:
        key = tuple(p[k] for k in RSM_KEYS)
        if key not in seen:
            seen.add(key)
            unique.append(p)
    return unique


def peers_sweep(defaults):
    """The RSM settings of a peers run (--sweep peers): the defaults and the cheaper camera
    and gather samples of the front, enough for a front to plot at 1920 x 1080, where the full
    sweep would take hours."""
    d = rsm_default(defaults)
    return [d, dict(d, aa_samples=4), dict(d, aa_samples=8), dict(d, aa_samples=8, samples=200)]


def light_sweep(defaults, scene, smoke=False):
    """The RSM settings of a world- or emitter-lit case: the defaults, camera samples and the
    samples of the light the scene has (world rays, or emitter samples) one at a time, and
    both raised together."""
    key = "emitter_samples" if "emitter" in scene else "world_samples"
    d = dict(rsm_default(defaults), **{key: defaults[key]})
    if smoke:
        return [d]
    points = [d]
    for aa in (4, 8, 32, 64):
        points.append(dict(d, aa_samples=aa))
    for factor in (0.25, 4.0):
        points.append(dict(d, **{key: int(d[key] * factor)}))
    points.append(dict(d, aa_samples=64, **{key: 4 * d[key]}))
    return points


def many_sweep(defaults, smoke=False):
    """The RSM settings of a many-lights case: the defaults and other camera sample counts."""
    d = rsm_default(defaults)
    return [d] if smoke else [d] + [dict(d, aa_samples=aa) for aa in (4, 8, 32, 64)]


def plan_cases(defaults, res, smoke=False, axes=AXES, scenes=SCENES,
               bounce_scenes=BOUNCE_SCENES, bounce_counts=BOUNCE_COUNTS,
               light_scenes=LIGHT_SCENES, light_bounces=LIGHT_BOUNCES, many_scenes=MANY_SCENES,
               cycles_spp=CYCLES_SPP,
               denoise_spp=DENOISE_SPP, bounce_spp=BOUNCE_SPP, ref_samples=REF_SAMPLES,
               axis_ref_samples=AXIS_REF_SAMPLES, eevee_samples=EEVEE_SAMPLES, sweep="full"):
    """The cases to render at ``res`` (N or (width, height)), in order: dicts with id, scene,
    bounces, axis, res ([width, height]), ref_samples, cycles_spp, denoise_spp (Cycles + OIDN
    sample counts, () for none), eevee (samples, 0 for none) and rsm (settings; the first is
    the default). A bounce count that a sweep case of the same scene renders is not a case of
    its own (the bounce axis reads the sweep's). sweep: 'full' (rsm_sweep) or 'peers'
    (peers_sweep) for the sweep cases. A non-square resolution's ids end in _WxH."""
    cases = []
    if "sweep" in axes:
        for scene in scenes:
            points = peers_sweep(defaults) if sweep == "peers" else rsm_sweep(defaults, smoke)
            cases.append({"id": scene, "scene": scene, "bounces": 1, "axis": "sweep",
                          "ref_samples": ref_samples, "cycles_spp": list(cycles_spp),
                          "denoise_spp": list(denoise_spp), "eevee": eevee_samples,
                          "rsm": points})
    if "bounces" in axes:
        for scene in bounce_scenes:
            for b in bounce_counts:
                if any(c["scene"] == scene and c["bounces"] == b for c in cases):
                    continue
                cases.append({"id": f"{scene}_b{b}", "scene": scene, "bounces": b,
                              "axis": "bounces", "ref_samples": axis_ref_samples,
                              "cycles_spp": list(bounce_spp), "denoise_spp": [], "eevee": 0,
                              "rsm": [rsm_default(defaults)]})
    if "light" in axes:
        # (scene, bounces, EEVEE samples, RSM settings): the world- and emitter-lit scenes,
        # then those lit by many lamps.
        light = [(scene, light_bounces, eevee_samples, light_sweep(defaults, scene, smoke))
                 for scene in light_scenes]
        light += [(scene, MANY_BOUNCES, 0, many_sweep(defaults, smoke)) for scene in many_scenes]
        for scene, bounces, eevee, rsm in light:
            # A smoke run's light case has no denoised Cycles: the sweep case's tests that.
            cases.append({"id": f"{scene}_b{bounces}", "scene": scene, "bounces": bounces,
                          "axis": "light", "ref_samples": axis_ref_samples,
                          "cycles_spp": list(bounce_spp if smoke else cycles_spp),
                          "denoise_spp": [] if smoke else list(denoise_spp),
                          "eevee": eevee, "rsm": rsm})
    w, h = res_of(res)
    for c in cases:
        c["res"] = [w, h]
        c["id"] += res_suffix((w, h))
    return cases


def fastest_at(rows, metric, target):
    """The fastest of ``rows`` whose ``metric`` is at most ``target``, or None."""
    fits = [r for r in rows if r[metric] <= target * (1 + 1e-12)]
    return min(fits, key=lambda r: r["time_s"]) if fits else None


def describe(settings):
    """'aa 8, gather 400, map 256, interp 4 px, radius 1' for a table or a tooltip."""
    interp = f"interp {settings['interp_step']} px" if settings["interpolation"] else "no interp"
    visibility = {0: "no visibility", 1: f"{settings['visibility_rays']} vis rays",
                  2: "all vis rays"}[int(settings["visibility"])]
    text = (f"aa {settings['aa_samples']}, gather {settings['samples']}, "
            f"map {settings['map_size']}, {interp}, radius {settings['radius']:g}, {visibility}")
    names = {"world_samples": "world rays", "emitter_samples": "emitter samples"}
    for key in LIGHT_KEYS:
        if key in settings:
            text += f", {settings[key]} {names[key]}"
    return text


def parse_res(text):
    """(width, height) of a --res value: 'N' (N x N) or 'WxH'."""
    m = re.fullmatch(r"\s*(\d+)\s*(?:[xX]\s*(\d+)\s*)?", str(text))
    if not m:
        raise ValueError(f"--res {text!r}: say N or WxH (256, 1920x1080)")
    w = int(m.group(1))
    h = int(m.group(2)) if m.group(2) else w
    if not (8 <= w <= 8192 and 8 <= h <= 8192):
        raise ValueError(f"--res {text!r}: each side from 8 to 8192 pixels")
    return w, h


def res_of(res):
    """(width, height) of a case's or a run's resolution: [w, h], or N from a renders.json
    written before non-square resolutions (N x N)."""
    if isinstance(res, int):
        return res, res
    w, h = res
    return int(w), int(h)


def res_text(res, sep=" x "):
    w, h = res_of(res)
    return f"{w}{sep}{h}"


def res_suffix(res):
    """What a case id carries of its resolution: nothing when square (the study's default
    and every run before 1920 x 1080), '_WxH' otherwise."""
    w, h = res_of(res)
    return "" if w == h else f"_{w}x{h}"


# ============================================================================ rendering (bpy)

def _blender_modules():
    import bpy  # noqa: F401 (only here: the analysis and the tests run without Blender)
    if TESTS_BLENDER not in sys.path:
        sys.path.insert(0, TESTS_BLENDER)
    if ADDON_DIR not in sys.path:
        sys.path.insert(0, ADDON_DIR)
    import render_scene  # the harness's Cycles and output settings, reused as they are
    import scenes
    import many_light_scenes
    import world_scenes
    return bpy, render_scene, scenes, world_scenes, many_light_scenes


def _file_hash(*paths):
    h = hashlib.sha256()
    for path in paths:
        with open(path, "rb") as f:
            h.update(f.read())
    return h.hexdigest()[:10]


class Renderer:
    """Builds a scene in this Blender and renders it with either engine, timed."""

    def __init__(self, out_dir, repeat):
        (self.bpy, self.render_scene, self.scenes, self.world_scenes,
         self.many_light_scenes) = _blender_modules()
        import rsm_render
        rsm_render.register()
        self.defaults = dict(rsm_render.core.DEFAULT_SETTINGS)
        self.swept_defaults = {k: self.defaults[k] for k in RSM_KEYS + LIGHT_KEYS}
        self.repeat = repeat
        self.out_dir = out_dir
        self.stats_lines = []
        lines = self.stats_lines

        @self.bpy.app.handlers.persistent  # kept when a file is opened
        def on_stats(line, *_):
            lines.append(str(line))
        self.bpy.app.handlers.render_stats.append(on_stats)
        self.rsm_render = rsm_render
        self.version = self.bpy.app.version_string
        self.has_oidn = compare.has_oidn()
        engines = self.bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items
        self.has_eevee_next = EEVEE_ENGINE in engines.keys()

    def build(self, name, res):
        """Build scene ``name`` at ``res`` ((width, height)) pixels, unless it is the one
        built last (each render sets every setting it depends on). The scenes are built
        square, at the height; a wider image keeps the camera's sensor fit (AUTO: the wider
        side spans the lens's field of view), as a user changing the output size would."""
        res = res_of(res)
        if getattr(self, "built", None) == (name, res):
            return
        bpy = self.bpy
        if "--factory-startup" not in sys.argv or name == "cornell_box":
            bpy.ops.wm.read_factory_settings(use_empty=False)
        if name == "cornell_box":
            bpy.ops.wm.open_mainfile(filepath=EXAMPLE_BLEND)
            source = _file_hash(EXAMPLE_BLEND)
        elif name in self.scenes.BUILDERS:
            self.scenes.BUILDERS[name](res[1])
            source = _file_hash(self.scenes.__file__)
        elif name in self.many_light_scenes.BUILDERS:  # on scenes.py's Cornell room
            self.many_light_scenes.BUILDERS[name](res[1])
            source = _file_hash(self.many_light_scenes.__file__, self.scenes.__file__)
        else:  # world_scenes.py builds on scenes.py and feature_scenes.py's helpers
            self.world_scenes.BUILDERS[name](res[1])
            source = _file_hash(self.world_scenes.__file__, self.scenes.__file__,
                                os.path.join(TESTS_BLENDER, "feature_scenes.py"))
        self.rsm_render.register()  # again: loading factory settings may have removed it
        scene = bpy.context.scene
        r = scene.render
        r.resolution_x, r.resolution_y = res
        r.resolution_percentage = 100
        r.threads_mode = "AUTO"
        self.close()  # the previous scene's file
        fd, self.exr = tempfile.mkstemp(suffix=".exr", dir=self.out_dir)
        os.close(fd)
        self.render_scene.setup_output(scene, self.exr)
        self.scene, self.res = scene, res
        self.source = source + _file_hash(self.render_scene.__file__)
        self.built = (name, res)

    def _pixels(self):
        image = self.bpy.data.images["Render Result"]
        image.save_render(self.exr, scene=self.scene)
        return self.render_scene.load_exr(self.exr, *self.res)

    def _render(self):
        """One timed render: (seconds, the engine's last stats line or '').

        Blender 4.5 hands the stats line to the render_stats handler; 3.4 calls it with None,
        so its stdout, where a background render prints the line, is read as well (fd 1 goes
        to a file for the render; Blender flushes after each line).
        """
        self.stats_lines.clear()
        sys.stdout.flush()
        saved = os.dup(1)
        with tempfile.TemporaryFile("w+b") as captured:
            os.dup2(captured.fileno(), 1)
            try:
                t0 = time.perf_counter()
                self.bpy.ops.render.render()
                seconds = time.perf_counter() - t0
            finally:
                sys.stdout.flush()
                os.dup2(saved, 1)
                os.close(saved)
            captured.seek(0)
            printed = captured.read().decode("utf-8", "replace").splitlines()
        lines = [s for s in self.stats_lines if s and s != "None"] + printed
        return seconds, next((s for s in reversed(lines) if "Hand-back" in s), "")

    def cycles(self, samples, seed, bounces, denoiser=None, pixels=True):
        """One timed Cycles render with ``bounces`` diffuse bounces (and as many in all),
        denoised by OpenImageDenoise with ``denoiser`` (an entry of DENOISERS) unless None:
        (image or None, seconds, {})."""
        self.scene.render.engine = "CYCLES"
        self.render_scene.setup_cycles(self.scene, bounces, samples, seed)
        if denoiser is not None:
            _, quality, prefilter = denoiser
            c = self.scene.cycles
            c.use_denoising = True
            c.denoiser = "OPENIMAGEDENOISE"
            c.denoising_input_passes = "RGB_ALBEDO_NORMAL"
            c.denoising_prefilter = prefilter
            if hasattr(c, "denoising_quality"):  # 4.1 and later
                c.denoising_quality = quality
            if hasattr(c, "denoising_use_gpu"):  # the CPU, as every other render here
                c.denoising_use_gpu = False
        seconds, _ = self._render()
        return (self._pixels() if pixels else None), seconds, {}

    def rsm(self, settings, bounces, pixels=True):
        """One timed RSM render with ``bounces`` diffuse bounces (0: direct light only):
        (image or None, seconds, {stage: seconds})."""
        self.scene.render.engine = "RSM"
        self.scene.rsm.indirect = bounces > 0
        self.scene.rsm.bounces = max(bounces, 1)  # as many as Cycles renders
        # Every swept setting, at the core's default where ``settings`` has none of it (an
        # earlier case on the same scene may have set it).
        for key, value in dict(self.swept_defaults, **settings).items():
            current = getattr(self.scene.rsm, key)
            if key == "visibility":
                value = VISIBILITY_NAMES[int(value)]
            setattr(self.scene.rsm, key, type(current)(value))
        seconds, line = self._render()
        return (self._pixels() if pixels else None), seconds, parse_stats(line)

    def eevee(self, samples):
        """One EEVEE Next render with ray-traced global illumination (screen-space rays for
        every surface, full resolution; no light probes baked): (image, seconds). Software
        GL here: its time is no measure of EEVEE."""
        scene = self.scene
        scene.render.engine = EEVEE_ENGINE
        e = scene.eevee
        e.taa_render_samples = samples
        e.use_raytracing = True
        e.ray_tracing_method = "SCREEN"
        e.ray_tracing_options.trace_max_roughness = 1.0  # diffuse surfaces traced too
        e.ray_tracing_options.resolution_scale = "1"
        filter_size = scene.render.filter_size
        scene.render.filter_size = 1.0  # Cycles renders with a 1-pixel box filter here
        try:
            seconds, _ = self._render()
            return self._pixels(), seconds
        finally:
            scene.render.filter_size = filter_size

    def reference(self, name, samples, bounces, cache_dir):
        """The two reference renders (seeds REF_SEEDS) with ``bounces`` diffuse bounces,
        cached with their settings in the file name."""
        os.makedirs(cache_dir, exist_ok=True)
        images, seconds = [], []
        for seed in REF_SEEDS:
            w, h = self.res
            size = f"{w}px" if w == h else f"{w}x{h}px"
            tag = (f"ref-{name}-{size}-bounces{bounces}-{samples}spp-seed{seed}-"
                   f"blender{self.version.split()[0]}-{self.source}.npz")
            path = os.path.join(cache_dir, tag)
            if os.path.exists(path):
                with np.load(path) as d:
                    images.append(d["image"])
                    seconds.append(float(d["seconds"]))
                print(f"  reference {tag} (cached)", flush=True)
                continue
            image, took, _ = self.cycles(samples, seed, bounces)
            np.savez_compressed(path + ".tmp.npz", image=image, seconds=took)
            os.replace(path + ".tmp.npz", path)
            images.append(image)
            seconds.append(took)
            print(f"  reference {tag}: {took:.1f} s", flush=True)
        return images, seconds

    def close(self):
        if getattr(self, "exr", None) and os.path.exists(self.exr):
            os.remove(self.exr)


def _jobs(case, denoisers):
    """The timed renders of a case (each rendered once per round)."""
    cid = case["id"]
    jobs = [{"case": cid, "method": "rsm", "key": f"{cid}/rsm/{i}", "settings": settings,
             "default": i == 0, "times": [], "stage_runs": []}
            for i, settings in enumerate(case["rsm"])]
    jobs += [{"case": cid, "method": "cycles", "key": f"{cid}/cycles/{spp}",
              "cycles_spp": spp, "times": []} for spp in case["cycles_spp"]]
    for denoiser in denoisers:
        jobs += [{"case": cid, "method": f"cycles_oidn_{denoiser[0]}", "denoiser": denoiser[0],
                  "key": f"{cid}/oidn_{denoiser[0]}/{spp}", "cycles_spp": spp, "times": [],
                  "_denoiser": denoiser} for spp in case["denoise_spp"]]
    return jobs


def collect(args):
    """Render everything; save renders.json (records) and renders.npz (images) in args.out."""
    os.makedirs(args.out, exist_ok=True)
    renderer = Renderer(args.out, args.repeat)
    cases = []
    for i, res in enumerate(args.res):  # each resolution's cases, with its own references
        cases += plan_cases(renderer.defaults, res, smoke=args.smoke, axes=args.axes,
                            scenes=args.scene, bounce_scenes=args.bounce_scene,
                            bounce_counts=args.bounce_counts, light_scenes=args.light_scene,
                            light_bounces=args.light_bounces, many_scenes=args.many_scene,
                            cycles_spp=args.cycles_spp_at[i], denoise_spp=args.denoise_spp_at[i],
                            bounce_spp=args.bounce_spp, ref_samples=args.ref_samples[i],
                            axis_ref_samples=args.axis_ref_samples,
                            eevee_samples=args.eevee_samples_at[i], sweep=args.sweep)
    notes = []
    denoisers = DENOISERS if renderer.has_oidn else ()
    if not renderer.has_oidn:
        notes.append(f"Blender {renderer.version} is built without OpenImageDenoise: no "
                     "denoised Cycles.")
    if not renderer.has_eevee_next and any(c["eevee"] for c in cases):
        notes.append(f"Blender {renderer.version} has no EEVEE Next: no EEVEE renders.")
    records, images = [], {}
    meta = {"blender": renderer.version, "res": list(args.res[0]), "repeat": args.repeat,
            "ref_seeds": list(REF_SEEDS), "cases": [{k: v for k, v in c.items() if k != "rsm"}
                                                   for c in cases],
            "defaults": dict(rsm_default(renderer.defaults),
                             **{k: renderer.defaults[k] for k in LIGHT_KEYS}),
            "smoke": args.smoke, "sweep": args.sweep, "notes": notes, "cpus": os.cpu_count(),
            "load_before": os.getloadavg()[0], "started": time.strftime("%Y-%m-%d %H:%M:%S"),
            "denoisers": [list(d) for d in denoisers]}
    t_start = time.perf_counter()
    ref_seconds_now = 0.0
    try:
        for case in cases:
            cid, bounces = case["id"], case["bounces"]
            print(f"{cid}: {case['scene']} at {res_text(case['res'], 'x')}, {bounces} diffuse "
                  "bounce(s)", flush=True)
            renderer.build(case["scene"], case["res"])
            t_ref = time.perf_counter()
            refs, ref_seconds = renderer.reference(case["scene"], case["ref_samples"], bounces,
                                                   os.path.join(args.out, "cache"))
            ref_seconds_now += time.perf_counter() - t_ref
            images[f"{cid}/ref0"], images[f"{cid}/ref1"] = refs
            meta[f"{cid}/ref_seconds"] = ref_seconds
            if args.references_only:
                continue
            case_denoisers = denoisers if case["denoise_spp"] else ()
            # One warm-up render per engine (kernels, caches, OpenImageDenoise's set-up), not
            # recorded; not in a smoke run, whose times are no measure.
            if not args.smoke:
                renderer.cycles(1, SWEEP_SEED, bounces, pixels=False)
                renderer.rsm(case["rsm"][0], bounces, pixels=False)
                for denoiser in case_denoisers:
                    renderer.cycles(1, SWEEP_SEED, bounces, denoiser, pixels=False)
            jobs = _jobs(case, case_denoisers)
            # Round robin: each round renders every job once, so that a burst of load from
            # elsewhere slows one run of many settings, not every run of one; the median of
            # the rounds is kept. A round starts with an untimed RSM render: the first RSM
            # render after a long Cycles render was measured up to 2x slower (0.8 s against
            # 0.35 s for the defaults here), which would have been the default's time.
            t0 = time.perf_counter()
            for round_ in range(args.repeat):
                if not args.smoke:
                    renderer.rsm(case["rsm"][0], bounces, pixels=False)
                for job in jobs:
                    first = round_ == 0
                    if job["method"] == "rsm":
                        image, seconds, stages = renderer.rsm(job["settings"], bounces,
                                                              pixels=first)
                        job["stage_runs"].append(stages)
                    else:
                        image, seconds, _ = renderer.cycles(
                            job["cycles_spp"], SWEEP_SEED, bounces, job.get("_denoiser"),
                            pixels=first)
                    job["times"].append(seconds)
                    if first:
                        images[job["key"]] = image
                print(f"  round {round_ + 1}/{args.repeat}: {len(jobs)} renders, "
                      f"{time.perf_counter() - t0:.0f} s", flush=True)
            if case["eevee"] and renderer.has_eevee_next:
                # Once, after the timed rounds: its time (software GL, shaders compiled in the
                # first render) is recorded but is no measure.
                image, seconds = renderer.eevee(case["eevee"])
                key = f"{cid}/eevee"
                images[key] = image
                jobs.append({"case": cid, "method": "eevee", "key": key,
                             "eevee_samples": case["eevee"], "times": [seconds]})
                print(f"  EEVEE Next, {case['eevee']} samples: {seconds:.1f} s (software GL)",
                      flush=True)
            for job in jobs:
                job.pop("_denoiser", None)
                runs = job.pop("stage_runs", None)
                if runs is not None:
                    job["stages"] = {st: statistics.median(r.get(st, math.nan) for r in runs)
                                     for st in STAGES}
            records.extend(jobs)
    finally:
        renderer.close()
    meta["render_seconds"] = time.perf_counter() - t_start
    meta["reference_seconds"] = ref_seconds_now
    meta["load_after"] = os.getloadavg()[0]
    with open(os.path.join(args.out, "renders.json"), "w") as f:
        json.dump({"meta": meta, "records": records}, f, indent=1)
    np.savez_compressed(os.path.join(args.out, "renders.npz"), **images)


# ============================================================================ analysis

def _fmt_pct(x):
    return f"{100 * x:.2f} %" if abs(x) < 0.1 else f"{100 * x:.1f} %"


def _fmt_ratio(x):
    return f"{x:.2f}x" if x < 10 else f"{x:.1f}x"


OIDN_METHODS = tuple(f"cycles_oidn_{name}" for name, _, _ in DENOISERS)


def analyse_case(case, meta, records, images):
    """The figures of one case: {rows, rsm, cycles, oidn: {method: rows}, eevee, default,
    front, noise, ref_display, t_eq, how_t, e_eq, how_e, oidn_at: {metric: (row, ratio)}}."""
    cid = case["id"]
    ref0, ref1 = images[f"{cid}/ref0"], images[f"{cid}/ref1"]
    ref = 0.5 * (ref0.astype(np.float64) + ref1)
    noise_one = rel_rmse(ref0, ref1) / math.sqrt(2.0)  # one seed
    noise = noise_one / math.sqrt(2.0)                  # their mean
    # The display errors between the two seeds: what one seed's noise alone measures.
    ref_display = {"srgb_rmse": srgb_rmse(ref0, ref1), "flip": flip_error(ref0, ref1),
                   "fail_share": display_share(ref0, ref1)}
    rows = []
    for rec in records:
        if rec["case"] != cid:
            continue
        img = images[rec["key"]]
        raw = rel_rmse(img, ref)
        row = {"case": cid, "scene": case["scene"], "bounces": case["bounces"],
               "axis": case["axis"], "method": rec["method"],
               "time_s": statistics.median(rec["times"]),
               "time_min_s": min(rec["times"]), "time_max_s": max(rec["times"]),
               "runs": len(rec["times"]), "rel_rmse": corrected(raw, noise),
               "rel_rmse_measured": raw, "ref_noise": noise,
               "bias": mean_bias(img, ref), "flip": flip_error(img, ref),
               "srgb_rmse": srgb_rmse(img, ref), "fail_share": display_share(img, ref),
               "ref_srgb_rmse": ref_display["srgb_rmse"], "ref_flip": ref_display["flip"],
               "ref_fail_share": ref_display["fail_share"]}
        if rec["method"].startswith("cycles"):
            row["cycles_spp"] = rec["cycles_spp"]
            row["denoiser"] = rec.get("denoiser", "")
            name = DENOISER_LABELS.get(row["denoiser"], "Cycles")
            row["label"] = f"{name} {rec['cycles_spp']} spp"
        elif rec["method"] == "eevee":
            row["eevee_samples"] = rec["eevee_samples"]
            row["label"] = (f"EEVEE Next, ray-traced GI, {rec['eevee_samples']} samples "
                            "(time: software GL)")
        else:
            row.update(rec["settings"])
            row["label"] = describe(rec["settings"])
            row["default"] = 1 if rec.get("default") else None
            for stage in STAGES:
                row[f"stage_{stage.lower().replace('-', '')}_s"] = rec["stages"].get(stage)
        rows.append(row)
    cyc = sorted((r for r in rows if r["method"] == "cycles"), key=lambda r: r["cycles_spp"])
    oidn = {m: sorted((r for r in rows if r["method"] == m), key=lambda r: r["cycles_spp"])
            for m in OIDN_METHODS}
    oidn = {m: v for m, v in oidn.items() if v}
    eevee = next((r for r in rows if r["method"] == "eevee"), None)
    rsm = [r for r in rows if r["method"] == "rsm"]
    points = [(r["time_s"], r["rel_rmse"]) for r in rsm]
    front = pareto_front(points)
    for i in front:
        rsm[i]["pareto"] = 1
    default = next(r for r in rsm if r.get("default"))
    picks = {}
    if case["axis"] == "sweep":
        # Presets come from the settings at the default visibility (PRESET_KEYS).
        same_vis = [i for i, r in enumerate(rsm)
                    if all(r[k] == default[k] for k in RSM_KEYS if k not in PRESET_KEYS)]
        picks = {ident: same_vis[j] for ident, j in
                 pick_presets([points[i] for i in same_vis], default["rel_rmse"]).items()}
        for ident, i in picks.items():
            rsm[i]["preset"] = ident
    times = [r["time_s"] for r in cyc]
    errors = [r["rel_rmse"] for r in cyc]
    t_eq, how_t = time_at_error(times, errors, default["rel_rmse"])
    e_eq, how_e = error_at_time(times, errors, default["time_s"])
    # The headline: the fastest denoised render (of every quality and sample count measured)
    # at most as far from the reference as RSM's default, by each measure; None when no
    # denoised render reaches it.
    denoised = [r for v in oidn.values() for r in v]
    oidn_at = {}
    if denoised:
        for metric in ("rel_rmse", "flip"):
            best = fastest_at(denoised, metric, default[metric])
            oidn_at[metric] = (best, best["time_s"] / default["time_s"] if best else None)
    return {"case": case, "rows": rows, "rsm": rsm, "cycles": cyc, "oidn": oidn,
            "eevee": eevee, "default": default, "front": front, "picks": picks,
            "noise": noise, "ref_display": ref_display, "t_eq": t_eq, "how_t": how_t,
            "e_eq": e_eq, "how_e": how_e, "oidn_at": oidn_at, "denoised": denoised}


def _case_title(case, meta):
    return (f"{case['id']}: {case['scene']} with {case['bounces']} diffuse "
            f"bounce{'' if case['bounces'] == 1 else 's'}, {res_text(case.get('res', meta['res']))} px")


def _reference_text(res, meta):
    case = res["case"]
    return (f"Cycles with {case['bounces']} diffuse bounce{'' if case['bounces'] == 1 else 's'}"
            f" ({len(meta['ref_seeds'])} x {case['ref_samples']} spp, its noise of "
            f"{_fmt_pct(res['noise'])} taken out of the rel RMSE)")


def _oidn_text(res, metric):
    """'Cycles + OIDN Fast 4 spp: 0.29 s (rel RMSE 5.40 %), Cycles + OIDN / RSM time =
    1.16x', or what the denoised renders reached when none reaches RSM's error."""
    fmt = _fmt_pct if metric == "rel_rmse" else (lambda v: f"{v:.3f}")
    name = "rel RMSE" if metric == "rel_rmse" else "FLIP"
    best, ratio = res["oidn_at"][metric]
    if best is not None:
        return (f"{best['label']}: {best['time_s']:.3f} s ({name} {fmt(best[metric])}), "
                f"Cycles + OIDN / RSM time = {_fmt_ratio(ratio)}")
    lowest = min(res["denoised"], key=lambda r: r[metric])
    slowest = max(r["time_s"] for r in res["denoised"])
    return (f"none of the denoised renders reaches it (lowest: {lowest['label']}, "
            f"{name} {fmt(lowest[metric])}); Cycles + OIDN / RSM time > "
            f"{_fmt_ratio(slowest / res['default']['time_s'])}")


def summary_lines(res, meta, presets_note):
    case, d = res["case"], res["default"]
    rd = res["ref_display"]
    lines = [
        f"{_case_title(case, meta)}, Blender {meta['blender']}; reference: "
        f"{_reference_text(res, meta)}; between its two seeds: sRGB RMSE "
        f"{rd['srgb_rmse']:.4f}, FLIP {rd['flip']:.3f}, "
        f"{_fmt_pct(rd['fail_share'])} of pixels off by > {metrics.FAIL_DIFF}",
        f"  RSM default ({describe(d)}): {d['time_s']:.3f} s, rel RMSE "
        f"{_fmt_pct(d['rel_rmse'])}, bias {100 * d['bias']:+.1f} %, FLIP {d['flip']:.3f}, "
        f"sRGB RMSE {d['srgb_rmse']:.4f}, {_fmt_pct(d['fail_share'])} of pixels off by > "
        f"{metrics.FAIL_DIFF}",
        f"  Cycles at RSM's error ({res['how_t']}): {res['t_eq']:.3f} s, "
        f"Cycles / RSM time = {_fmt_ratio(res['t_eq'] / d['time_s'])}",
        f"  Cycles at RSM's time ({res['how_e']}): rel RMSE {_fmt_pct(res['e_eq'])}, "
        "Cycles / RSM error = " + (f"{res['e_eq'] / d['rel_rmse']:.2f}x" if d["rel_rmse"] > 0
                                   else "- (RSM's error is below the reference's noise)"),
    ]
    if res["oidn_at"]:
        lines.append(f"  fastest Cycles + OIDN at RSM's rel RMSE: {_oidn_text(res, 'rel_rmse')}")
        lines.append(f"  fastest Cycles + OIDN at RSM's FLIP: {_oidn_text(res, 'flip')}")
    e = res["eevee"]
    if e is not None:
        lines.append(f"  EEVEE Next, ray-traced GI, {e['eevee_samples']} samples: rel RMSE "
                     f"{_fmt_pct(e['rel_rmse'])}, bias {100 * e['bias']:+.1f} %, FLIP "
                     f"{e['flip']:.3f}, sRGB RMSE {e['srgb_rmse']:.4f} (its {e['time_s']:.1f} s "
                     "are software GL: no measure)")
    if res["picks"]:
        lines.append(f"  {presets_note}:")
        for ident, i in res["picks"].items():
            r = res["rsm"][i]
            lines.append(f"    {ident.title():8} {describe(r)}: {r['time_s']:.3f} s, "
                         f"rel RMSE {_fmt_pct(r['rel_rmse'])}")
    return lines


def headline_table(results, meta, with_res=False):
    """Markdown: per case with denoised Cycles, RSM's default against the fastest denoised
    configuration at equal error, by relative RMSE and by FLIP (with_res: each case's
    resolution in its name)."""
    out = ["| case | RSM default | fastest Cycles + OIDN at RSM's rel RMSE | time ratio | "
           "fastest Cycles + OIDN at RSM's FLIP | time ratio | raw Cycles at RSM's rel RMSE "
           "| EEVEE Next (error only) |",
           "| --- | --- | --- | ---: | --- | ---: | --- | --- |"]
    for res in results:
        if not res["oidn_at"]:
            continue
        d = res["default"]
        b = res["case"]["bounces"]
        size = f", {res_text(res['case'].get('res', meta['res']))}" if with_res else ""
        cells = [f"{res['case']['scene']}{size}, {b} bounce{'' if b == 1 else 's'}",
                 f"{d['time_s']:.3f} s, {_fmt_pct(d['rel_rmse'])}, FLIP {d['flip']:.3f}"]
        for metric in ("rel_rmse", "flip"):
            best, ratio = res["oidn_at"][metric]
            if best is None:
                slowest = max(r["time_s"] for r in res["denoised"])
                lowest = min(r[metric] for r in res["denoised"])
                shown = _fmt_pct(lowest) if metric == "rel_rmse" else f"{lowest:.3f}"
                cells += [f"none (lowest {shown})",
                          f"> {_fmt_ratio(slowest / d['time_s'])}"]
            else:
                shown = (_fmt_pct(best[metric]) if metric == "rel_rmse"
                         else f"{best[metric]:.3f}")
                cells += [f"{best['label'].replace('Cycles + OIDN ', '')}: "
                          f"{best['time_s']:.3f} s, {shown}", _fmt_ratio(ratio)]
        cells.append(f"{res['t_eq']:.3f} s, {_fmt_ratio(res['t_eq'] / d['time_s'])} "
                     f"({res['how_t']})")
        e = res["eevee"]
        cells.append(f"{_fmt_pct(e['rel_rmse'])} (bias {100 * e['bias']:+.0f} %), FLIP "
                     f"{e['flip']:.3f}" if e else "-")
        out.append("| " + " | ".join(cells) + " |")
    return out if len(out) > 2 else []


def bounce_table(results, bounce_scenes, bounce_counts):
    """Markdown: the bounce axis, RSM's default at each bounce count against Cycles with as
    many diffuse bounces."""
    out = ["| scene | bounces | RSM time s | rel RMSE | bias | FLIP | sRGB RMSE | reference "
           "noise | raw Cycles at RSM's rel RMSE |",
           "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |"]
    for scene in bounce_scenes:
        for b in bounce_counts:
            res = next((r for r in results if r["case"]["scene"] == scene
                        and r["case"]["bounces"] == b and r["case"]["axis"] != "light"), None)
            if res is None:
                continue
            d = res["default"]
            out.append(f"| {scene} | {b} | {d['time_s']:.3f} | {_fmt_pct(d['rel_rmse'])} | "
                       f"{100 * d['bias']:+.1f} % | {d['flip']:.3f} | {d['srgb_rmse']:.4f} | "
                       f"{_fmt_pct(res['noise'])} | {res['t_eq']:.3f} s, "
                       f"{_fmt_ratio(res['t_eq'] / d['time_s'])} ({res['how_t']}) |")
    return out if len(out) > 2 else []


def analyse(out, presets_path, figure_path, readme_path, peers_dir=None):
    """Metrics, CSV, plots, tables, presets and the printed summary from out/renders.*.
    presets_path, figure_path, readme_path: where the presets, the Cornell box's figure and
    the README table go (None: nowhere); peers_dir: a peers run's, where every case's figure
    goes (its README block is README_PEERS)."""
    with open(os.path.join(out, "renders.json")) as f:
        data = json.load(f)
    meta, records = data["meta"], data["records"]
    with np.load(os.path.join(out, "renders.npz")) as d:
        images = {k: d[k] for k in d.files}
    cases = meta["cases"]
    # The case whose figures are published: the Cornell box (a smoke run: its sweep case).
    sweep_ids = [c["id"] for c in cases if c["axis"] == "sweep"]
    publish = PRESET_SCENE if PRESET_SCENE in sweep_ids else (sweep_ids or [None])[0]
    summary, rows, results = [f"note: {n}" for n in meta.get("notes", [])], [], []
    all_presets, published_table = None, None
    for case in cases:
        res = analyse_case(case, meta, records, images)
        results.append(res)
        rows.extend(res["rows"])
        name = case["id"]
        ours = name == publish and presets_path
        summary.extend(summary_lines(
            res, meta, "the addon's presets" if ours
            else "presets picked on this case (the addon's come from the Cornell box)"))
        if name == publish or not meta["smoke"]:  # a smoke run plots one case (0.5 s each)
            plot(res, meta, os.path.join(out, f"accuracy_{name}.png"),
                 "the addon's quality presets" if ours
                 else "quality presets, picked on this front")
            if peers_dir:
                os.makedirs(peers_dir, exist_ok=True)
                shutil.copyfile(os.path.join(out, f"accuracy_{name}.png"),
                                os.path.join(peers_dir, f"accuracy_{name}.png"))
        table = markdown_table(res, meta)
        with open(os.path.join(out, f"accuracy_{name}.md"), "w") as f:
            f.write(table)
        if name == publish:
            published_table = table
            all_presets = presets_document(res, meta)
            if figure_path:
                shutil.copyfile(os.path.join(out, f"accuracy_{name}.png"), figure_path)
    bounce_scenes = list(dict.fromkeys(c["scene"] for c in cases if c["axis"] == "bounces"))
    bounce_counts = sorted({c["bounces"] for c in cases if c["axis"] == "bounces"} |
                           {c["bounces"] for c in cases if c["axis"] == "sweep"
                            and c["scene"] in bounce_scenes})
    resolutions = list(dict.fromkeys(res_text(c.get("res", meta["res"])) for c in cases))
    head = headline_table(results, meta, with_res=len(resolutions) > 1)
    bounces = bounce_table(results, bounce_scenes, bounce_counts)
    minutes = meta.get("render_seconds", 0.0) / 60.0
    took = (f"renders took {minutes:.1f} min ({meta.get('reference_seconds', 0.0) / 60.0:.1f} "
            f"of it for references not cached) on {meta['cpus']} CPUs (load average "
            f"{meta['load_before']:.1f} before, {meta['load_after']:.1f} after)")
    doc = [f"{' and '.join(resolutions)} px, Blender {meta['blender']}, {meta['cpus']} CPUs, "
           f"{meta['started']}; times: median of {meta['repeat']} renders, export to pixels; "
           f"{took}."]
    doc += [f"Note: {n}" for n in meta.get("notes", [])]
    if head:
        doc += ["", "RSM's default against the fastest Cycles + OpenImageDenoise render (Fast: "
                "quality and prefilter Fast; High: quality High, prefilter Accurate; "
                f"{', '.join(str(s) for s in _denoise_spp(cases))} spp) at most as far from "
                "the reference, by relative RMSE and by FLIP; time ratio = that render's time "
                "/ RSM's (under 1: RSM is slower):", ""] + head
    if bounces:
        doc += ["", "Bounces: RSM's default settings with Bounces = N against Cycles with N "
                "diffuse bounces:", ""] + bounces
    summary_md = "\n".join(doc) + "\n"
    with open(os.path.join(out, "accuracy_summary.md"), "w") as f:
        f.write(summary_md)
    if readme_path and peers_dir:
        write_readme_table(readme_path, summary_md, README_PEERS)
    elif readme_path and published_table is not None:
        write_readme_table(readme_path, summary_md + "\n" + published_table)
    write_csv(os.path.join(out, "accuracy.csv"), rows)
    if presets_path and all_presets is not None:
        with open(presets_path, "w") as f:
            json.dump(all_presets, f, indent=2)
            f.write("\n")
    if head:
        summary += ["headline, RSM default against the fastest Cycles + OIDN at equal error:"]
        for res in results:
            if res["oidn_at"]:
                summary.append(f"  {res['case']['id']}: by rel RMSE "
                               f"{_oidn_text(res, 'rel_rmse')}; by FLIP "
                               f"{_oidn_text(res, 'flip')}")
    if bounces:
        summary += ["bounce axis (RSM default against Cycles with as many diffuse bounces):"]
        summary += ["  " + line for line in bounces]
    summary.append(f"{took}; outputs in {out}")
    print("\n".join(summary))
    with open(os.path.join(out, "summary.txt"), "w") as f:
        f.write("\n".join(summary) + "\n")
    return rows


def _denoise_spp(cases):
    return sorted({s for c in cases for s in c["denoise_spp"]})


def presets_document(res, meta):
    """The addon's presets file: settings of each preset, and what it measured."""
    names = {ident: label for ident, label, _ in PRESET_RULES}
    presets = []
    for ident, i in res["picks"].items():
        r = res["rsm"][i]
        presets.append({
            "id": ident, "name": names[ident],
            "settings": {k: r[k] for k in PRESET_KEYS},
            "time_s": round(r["time_s"], 4), "rel_rmse": round(r["rel_rmse"], 5),
            "bias": round(r["bias"], 5), "flip": round(r["flip"], 5),
        })
    case = res["case"]
    return {
        "written_by": "bench/accuracy_vs_time.py (do not edit by hand: re-run it)",
        "scene": case["scene"], "resolution": list(res_of(case.get("res", meta["res"]))),
        "blender": meta["blender"], "cpus": meta["cpus"], "measured": meta["started"],
        "reference": f"Cycles, {case['bounces']} diffuse bounce, {len(meta['ref_seeds'])} x "
                     f"{case['ref_samples']} spp (noise {100 * res['noise']:.2f} %)",
        "presets": presets,
    }


CSV_COLUMNS = ("case", "scene", "bounces", "axis", "method", "denoiser", "label",
               "cycles_spp", "eevee_samples") + RSM_KEYS + LIGHT_KEYS + (
    "time_s", "time_min_s", "time_max_s", "runs", "rel_rmse", "rel_rmse_measured", "ref_noise",
    "bias", "flip", "srgb_rmse", "fail_share", "ref_srgb_rmse", "ref_flip", "ref_fail_share",
    "pareto", "default", "preset") + tuple(
    f"stage_{s.lower().replace('-', '')}_s" for s in STAGES)


def write_csv(path, rows):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if row.get(k) is None else
                            (f"{row[k]:.6g}" if isinstance(row.get(k), float) else row[k]))
                        for k in CSV_COLUMNS})


TABLE_HEADER = ("| method | settings | time s | rel RMSE | bias | FLIP | sRGB RMSE | "
                f"> {metrics.FAIL_DIFF} |")


def markdown_table(res, meta):
    case, rsm, front, default = res["case"], res["rsm"], res["front"], res["default"]
    preset_of = {i: ident.title() for ident, i in res["picks"].items()}
    t_eq, e_eq = res["t_eq"], res["e_eq"]
    out = [f"{_case_title(case, meta)}, Blender {meta['blender']}, {meta['cpus']} CPUs; error "
           f"against {_reference_text(res, meta)}; time: median of {meta['repeat']} renders.",
           "",
           f"RSM's default renders in {default['time_s']:.3f} s with "
           f"{_fmt_pct(default['rel_rmse'])} error; Cycles needs {t_eq:.3f} s for that error "
           f"({res['how_t']}), {_fmt_ratio(t_eq / default['time_s'])} RSM's time, and reaches "
           f"{_fmt_pct(e_eq)} in RSM's time ({res['how_e']}).", ""]
    if res["oidn_at"]:
        out += [f"Fastest Cycles + OIDN at RSM's rel RMSE: {_oidn_text(res, 'rel_rmse')}; at "
                f"RSM's FLIP: {_oidn_text(res, 'flip')}.", ""]
    out += [TABLE_HEADER, "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]

    def line(method, label, r, seconds=None):
        out.append(f"| {method} | {label} | {seconds or format(r['time_s'], '.3f')} | "
                   f"{_fmt_pct(r['rel_rmse'])} | {100 * r['bias']:+.1f} % | {r['flip']:.3f} | "
                   f"{r['srgb_rmse']:.4f} | {_fmt_pct(r['fail_share'])} |")
    # A sweep shows its front and default; a case of few settings shows them all.
    shown = (set(front) | {rsm.index(default)}) if case["axis"] == "sweep" else range(len(rsm))
    for i in sorted(shown, key=lambda i: rsm[i]["time_s"]):
        tags = [t for t in (preset_of.get(i), "default" if rsm[i] is default else None,
                            "front" if i in front else None) if t]
        line(" ".join(["RSM"] + ([", ".join(tags)] if tags else [])), describe(rsm[i]), rsm[i])
    for r in res["cycles"]:
        line("Cycles", f"{r['cycles_spp']} spp", r)
    for method, curve in res["oidn"].items():
        for r in curve:
            line(DENOISER_LABELS[r["denoiser"]], f"{r['cycles_spp']} spp", r)
    e = res["eevee"]
    if e is not None:
        line("EEVEE Next", f"ray-traced GI, {e['eevee_samples']} samples", e,
             seconds=f"({e['time_s']:.1f}, software GL)")
    return "\n".join(out) + "\n"


def write_readme_table(path, table, markers=(README_BEGIN, README_END)):
    """Replace the text between the README's markers with the table (if the markers exist)."""
    if not os.path.exists(path):
        return
    with open(path) as f:
        text = f.read()
    begin, end_marker = markers
    start, end = text.find(begin), text.find(end_marker)
    if start < 0 or end < start:
        return
    text = text[:start + len(begin)] + "\n" + table + text[end:]
    with open(path, "w") as f:
        f.write(text)


OIDN_STYLE = {"cycles_oidn_fast": ("-^", "#4393c3"), "cycles_oidn_high": ("-v", "#053061")}


def plot(res, meta, path, presets_label="quality presets, picked on this front"):
    """Error against time, relative RMSE (left) and FLIP (right): RSM's settings and their
    Pareto front, raw and denoised Cycles by sample count, EEVEE Next's error as a line."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    case, rsm, cyc, default = res["case"], res["rsm"], res["cycles"], res["default"]
    fig, axes = plt.subplots(1, 2, figsize=(13.0, 5.6), dpi=100)
    for ax, metric in zip(axes, ("rel_rmse", "flip")):
        scale = 100.0 if metric == "rel_rmse" else 1.0
        ax.set_xscale("log")  # before the formatters, which setting a scale replaces
        ax.set_yscale("log")

        def y(r):
            return scale * r[metric]
        ax.scatter([r["time_s"] for r in rsm], [y(r) for r in rsm], s=14, color="#f4a582",
                   alpha=0.8, label="RSM, each setting measured", zorder=2)
        front = pareto_front([(r["time_s"], r[metric]) for r in rsm])
        fr = [rsm[i] for i in front]
        ax.plot([r["time_s"] for r in fr], [y(r) for r in fr], "-o", color="#d6604d", lw=2,
                ms=5, label="RSM, Pareto front of its settings", zorder=3)
        b = case["bounces"]
        ax.plot([r["time_s"] for r in cyc], [y(r) for r in cyc], "-s", color="#2166ac", lw=2,
                ms=5, label=f"Cycles, {b} bounce{'' if b == 1 else 's'}, samples per pixel",
                zorder=3)
        for r in cyc:
            ax.annotate(f"{r['cycles_spp']}", (r["time_s"], y(r)), textcoords="offset points",
                        xytext=(5, 4), fontsize=8, color="#2166ac")
        for method, curve in res["oidn"].items():
            style, colour = OIDN_STYLE[method]
            ax.plot([r["time_s"] for r in curve], [y(r) for r in curve], style, color=colour,
                    lw=1.5, ms=5, label=f"{DENOISER_LABELS[curve[0]['denoiser']]}, samples "
                                        "per pixel", zorder=3)
            for r in curve:
                ax.annotate(f"{r['cycles_spp']}", (r["time_s"], y(r)),
                            textcoords="offset points", xytext=(-4, -11), fontsize=7,
                            color=colour)
        ax.plot([default["time_s"]], [y(default)], "*", color="black", ms=15,
                label=f"RSM default ({default['time_s']:.2f} s)", zorder=5)
        for n, (ident, i) in enumerate(res["picks"].items()):
            r = rsm[i]
            ax.plot([r["time_s"]], [y(r)], "D", color="#762a83", ms=8, zorder=4,
                    label=None if n else presets_label)
            # Below, above, below: neighbouring presets' names do not overlap.
            ax.annotate(ident.title(), (r["time_s"], y(r)), textcoords="offset points",
                        xytext=(-8, -15) if n % 2 == 0 else (-30, 9), fontsize=9,
                        color="#762a83", fontweight="bold")
        e = res["eevee"]
        if e is not None:
            ax.axhline(y(e), color="#1b7837", ls=":", lw=1.5,
                       label=f"EEVEE Next, ray-traced GI, {e['eevee_samples']} samples "
                             "(error only: software GL here)")
        if metric == "rel_rmse":
            ax.axhline(100 * res["noise"], color="gray", ls="--", lw=1,
                       label=f"reference noise {_fmt_pct(res['noise'])} (taken out of every "
                             "error)")
            ax.set_ylabel("relative RMSE against the Cycles reference")
            ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g} %"))
            ax.yaxis.set_minor_formatter(FuncFormatter(
                lambda v, _: f"{v:g} %" if f"{v:g}"[0] in "25" else ""))
        else:
            ax.axhline(res["ref_display"]["flip"], color="gray", ls="--", lw=1,
                       label="FLIP between the reference's two seeds")
            ax.set_ylabel("FLIP against the Cycles reference (sRGB, LDR)")
            ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            ax.yaxis.set_minor_formatter(FuncFormatter(
                lambda v, _: f"{v:g}" if f"{v:g}".lstrip("0.")[:1] in "235" else ""))
        ax.set_xlabel("render time, s (median; export to pixels)")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(FuncFormatter(
            lambda v, _: f"{v:g}" if f"{v:g}".lstrip("0.")[:1] in "25" else ""))
        ax.grid(True, which="both", alpha=0.25)
    axes[0].legend(fontsize=7, loc="upper right")  # the same series in both panels
    axes[1].legend(handles=[h for h, l in zip(*axes[1].get_legend_handles_labels())
                            if l.startswith("FLIP between")], fontsize=7, loc="upper right")
    fig.suptitle(f"{case['scene'].replace('_', ' ')}, {case['bounces']} diffuse "
                 f"bounce{'' if case['bounces'] == 1 else 's'}, "
                 f"{res_text(case.get('res', meta['res']), 'x')}: "
                 f"error against time (Blender {meta['blender'].split()[0]}, {meta['cpus']} "
                 "CPUs)", fontsize=11)
    fig.subplots_adjust(left=0.07, right=0.99, bottom=0.09, top=0.93, wspace=0.2)
    fig.savefig(path)
    plt.close(fig)


# ============================================================================ main

def parse_args(argv):
    p = argparse.ArgumentParser(prog="accuracy_vs_time.py",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--axis", dest="axes", action="append", choices=AXES,
                   help=f"which cases (default all: {', '.join(AXES)})")
    p.add_argument("--scene", action="append",
                   help=f"a sweep case's scene (default: {', '.join(SCENES)})")
    p.add_argument("--bounce-scene", action="append",
                   help=f"a bounce case's scene (default: {', '.join(BOUNCE_SCENES)})")
    p.add_argument("--bounce-counts", type=int, nargs="+", default=list(BOUNCE_COUNTS))
    p.add_argument("--light-scene", action="append",
                   help=f"a world- or emitter-lit scene (default: {', '.join(LIGHT_SCENES)})")
    p.add_argument("--many-scene", action="append",
                   help=f"a scene lit by many lamps, a light case at {MANY_BOUNCES} bounce "
                        f"(default: {', '.join(MANY_SCENES)}; --smoke: none)")
    p.add_argument("--light-bounces", type=int, default=LIGHT_BOUNCES,
                   help="diffuse bounces of the light cases (default 0: direct light)")
    p.add_argument("--res", nargs="+", type=parse_res,
                   help="N (N x N) or WxH, one or more: each resolution renders every case "
                        "against references of its own (default 256; --smoke: 32)")
    p.add_argument("--sweep", choices=("full", "peers"), default="full",
                   help="the sweep cases' RSM settings: full (the grid the presets come "
                        "from) or peers (the defaults and three cheaper settings: a peers "
                        "run, whose table and figures go to README_PEERS and bench/peers)")
    p.add_argument("--repeat", type=int,
                   help="timed renders per setting, of which the median (default 3; --smoke: 1)")
    p.add_argument("--ref-samples", type=int, nargs="+", default=[REF_SAMPLES],
                   help="samples of each of a sweep case's two reference renders (one per "
                        "--res, or one for all)")
    p.add_argument("--axis-ref-samples", type=int, default=AXIS_REF_SAMPLES,
                   help="the same for the bounce and light cases")
    p.add_argument("--cycles-spp", type=int, nargs="+", default=list(CYCLES_SPP))
    p.add_argument("--denoise-spp", type=int, nargs="*", default=list(DENOISE_SPP),
                   help="Cycles + OIDN sample counts (none: no denoised Cycles)")
    p.add_argument("--max-spp", type=int, nargs="+",
                   help="per --res, the most samples of raw and denoised Cycles rendered "
                        "there (a 1920 x 1080 render takes 31.6x a 256 x 256 one's time)")
    p.add_argument("--bounce-spp", type=int, nargs="+", default=list(BOUNCE_SPP))
    p.add_argument("--eevee-samples", type=int, nargs="+", default=[EEVEE_SAMPLES],
                   help="EEVEE Next's samples (0: no EEVEE), one per --res or one for all")
    p.add_argument("--references-only", action="store_true",
                   help="render (and cache) the references only")
    p.add_argument("--out", default=DEFAULT_OUT)
    p.add_argument("--smoke", action="store_true",
                   help="32 x 32, one case of each axis: two RSM settings (one outside the "
                        "sweep), Cycles at 1 and 4 spp, denoised at 1, tiny references, no "
                        "EEVEE; writes presets, figure and table into --out only")
    p.add_argument("--analyse", metavar="DIR", help="only analyse the renders saved in DIR")
    a = p.parse_args(argv)
    if a.smoke:
        a.repeat = a.repeat or 1
        a.scene = a.scene or ["cornell_spot"]
        a.bounce_scene = a.bounce_scene or ["cornell_spot"]
        if a.bounce_counts == list(BOUNCE_COUNTS):
            a.bounce_counts = [1, 2]
        a.light_scene = a.light_scene or ["cornell_emitter"]
        a.many_scene = a.many_scene or []
        if a.cycles_spp == list(CYCLES_SPP):
            a.cycles_spp = [1, 4]
        if a.bounce_spp == list(BOUNCE_SPP):
            a.bounce_spp = [1]
        if a.denoise_spp == list(DENOISE_SPP):
            a.denoise_spp = [1]
        if a.ref_samples == [REF_SAMPLES]:
            a.ref_samples = [16]
        if a.axis_ref_samples == AXIS_REF_SAMPLES:
            a.axis_ref_samples = 4
        if a.eevee_samples == [EEVEE_SAMPLES]:
            a.eevee_samples = [0]  # its first render compiles shaders for seconds
    a.res = a.res or [(32, 32) if a.smoke else (256, 256)]
    n = len(a.res)

    def per_res(values, name):
        if len(values) == 1:
            return list(values) * n
        if len(values) != n:
            p.error(f"{name}: one value, or one per --res ({n})")
        return list(values)
    a.ref_samples = per_res(a.ref_samples, "--ref-samples")
    a.eevee_samples_at = per_res(a.eevee_samples, "--eevee-samples")
    limits = per_res(a.max_spp, "--max-spp") if a.max_spp else [None] * n
    a.cycles_spp_at = [[s for s in a.cycles_spp if m is None or s <= m] for m in limits]
    a.denoise_spp_at = [[s for s in a.denoise_spp if m is None or s <= m] for m in limits]
    a.repeat = a.repeat or 3
    a.axes = a.axes or list(AXES)
    a.scene = a.scene or list(SCENES)
    a.bounce_scene = a.bounce_scene or list(BOUNCE_SCENES)
    a.light_scene = a.light_scene or list(LIGHT_SCENES)
    a.many_scene = list(MANY_SCENES) if a.many_scene is None else a.many_scene
    a.out = os.path.abspath(a.out)
    return a


def published_paths(smoke, out, case_ids, sweep="full"):
    """Where the presets, the README figure, the README table and a peers run's figures go."""
    if smoke:
        return os.path.join(out, "presets.json"), os.path.join(
            out, "accuracy_cornell.png"), None, None
    if sweep == "peers":  # its own README block and figures; the presets need the full sweep
        return None, None, README, PEERS_FIGURES
    if PRESET_SCENE not in case_ids:
        return None, None, None, None
    return PRESETS_JSON, README_FIGURE, README, None


def _analysis_available():
    try:
        import flip_evaluator  # noqa: F401
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def main():
    # FLIP's OpenMP threads spin while they wait: on this shared 2-core machine one 32 x 32
    # evaluation took 0.086 s with them and 0.001 s on one thread (256 x 256: 0.17 s and
    # 0.09 s). Nothing else here uses OpenMP (the core and Cycles have their own threads). Set
    # before flip-evaluator loads libgomp, and inherited by the --analyse process.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    args = parse_args(compare.script_args(sys.argv))
    if args.analyse:
        args.out = os.path.abspath(args.analyse)
        with open(os.path.join(args.out, "renders.json")) as f:
            meta = json.load(f)["meta"]
        ids = [c["id"] for c in meta["cases"]]
        analyse(args.out, *published_paths(meta["smoke"], args.out, ids,
                                           meta.get("sweep", "full")))
        return 0
    collect(args)
    if args.references_only:
        return 0
    if _analysis_available():
        with open(os.path.join(args.out, "renders.json")) as f:
            ids = [c["id"] for c in json.load(f)["meta"]["cases"]]
        analyse(args.out, *published_paths(args.smoke, args.out, ids, args.sweep))
        return 0
    venv_python = os.path.join(REPO, ".venv", "bin", "python")
    cmd = [venv_python, os.path.abspath(__file__), "--analyse", args.out]
    if not os.path.exists(venv_python):
        print("flip-evaluator or matplotlib is missing here; analyse with: "
              + " ".join(cmd[1:]), file=sys.stderr)
        return 1
    sys.stdout.flush()
    return subprocess.call(cmd)


if __name__ == "__main__":
    try:
        code = main()
    except BaseException:
        import traceback
        traceback.print_exc()
        code = 3
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # the bpy module can hang in its exit handlers (see render_scene.py)
