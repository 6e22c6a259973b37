"""Accuracy against time: RSM settings and Cycles sample counts against a Cycles reference.

    .venv/bin/python bench/accuracy_vs_time.py                       (the bpy module)
    blender -b --factory-startup --python bench/accuracy_vs_time.py -- [options]

For each scene (the bundled example ``cornell_box`` from examples/cornell_box.blend, and
``sun_room`` from tests/blender/scenes.py; any scene of that file can be named) it renders a
Cycles reference with one diffuse bounce (two seeds of many samples, averaged; cached in
bench/out/cache with the settings in the file name), then sweeps RSM settings (camera samples,
gather samples, map size, interpolation on/off and its step, radius) and Cycles sample counts.
Every render is timed in this one Blender process as an artist waits for it (the time of
``bpy.ops.render.render``: export to pixels, median of --repeat runs after one warm-up render),
and compared with the reference: relative RMSE, mean bias and FLIP (flip-evaluator, LDR on the
sRGB image as shown with the Standard view).

The reference has noise of its own, measured from its two seeds. It adds to every measured
error in quadrature, so the errors plotted and compared are corrected for it,
sqrt(measured^2 - noise^2); the CSV has both.

Writes into --out (bench/out): accuracy.csv, accuracy_<scene>.png and accuracy_<scene>.md;
prints a summary: RSM at its default against Cycles at equal error and at equal time. With the
cornell_box scene it also writes the quality presets the addon offers
(addon/rsm_render/presets.json, picked from the Pareto front of the RSM settings), the README
figure (bench/accuracy_cornell.png) and the README table between its markers; --smoke writes
those into --out instead.

The renders need Blender; the analysis needs numpy, flip-evaluator and matplotlib (the
venv's). Under Blender 3.4, whose Python lacks the last two, the renders are saved in --out
and the analysis runs in .venv/bin/python (``--analyse DIR`` does only that part).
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
REF_SAMPLES = 2048
REF_SEEDS = (1, 2)     # never the sweep's seed: a reference sharing its sample sequence with a
SWEEP_SEED = 0         # sweep render would make that render's error look smaller
SCENES = ("cornell_box", "sun_room")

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
    worse than fewer (a noisy point above an earlier one is replaced by the earlier error)."""
    pts = sorted(zip(times, errors))
    out, best = [], math.inf
    for t, e in pts:
        best = min(best, e)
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


def describe(settings):
    """'aa 8, gather 400, map 256, interp 4 px, radius 1' for a table or a tooltip."""
    interp = f"interp {settings['interp_step']} px" if settings["interpolation"] else "no interp"
    visibility = {0: "no visibility", 1: f"{settings['visibility_rays']} vis rays",
                  2: "all vis rays"}[int(settings["visibility"])]
    return (f"aa {settings['aa_samples']}, gather {settings['samples']}, "
            f"map {settings['map_size']}, {interp}, radius {settings['radius']:g}, {visibility}")


# ============================================================================ rendering (bpy)

def _blender_modules():
    import bpy  # noqa: F401 (only here: the analysis and the tests run without Blender)
    if TESTS_BLENDER not in sys.path:
        sys.path.insert(0, TESTS_BLENDER)
    if ADDON_DIR not in sys.path:
        sys.path.insert(0, ADDON_DIR)
    import render_scene  # the harness's Cycles and output settings, reused as they are
    import scenes
    return bpy, render_scene, scenes


def _file_hash(*paths):
    h = hashlib.sha256()
    for path in paths:
        with open(path, "rb") as f:
            h.update(f.read())
    return h.hexdigest()[:10]


class Renderer:
    """Builds a scene in this Blender and renders it with either engine, timed."""

    def __init__(self, out_dir, repeat):
        self.bpy, self.render_scene, self.scenes = _blender_modules()
        import rsm_render
        rsm_render.register()
        self.defaults = dict(rsm_render.core.DEFAULT_SETTINGS)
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

    def build(self, name, res):
        bpy = self.bpy
        if "--factory-startup" not in sys.argv or name == "cornell_box":
            bpy.ops.wm.read_factory_settings(use_empty=False)
        if name == "cornell_box":
            bpy.ops.wm.open_mainfile(filepath=EXAMPLE_BLEND)
            source = _file_hash(EXAMPLE_BLEND)
        else:
            self.scenes.BUILDERS[name](res)
            source = _file_hash(self.scenes.__file__)
        self.rsm_render.register()  # again: loading factory settings may have removed it
        scene = bpy.context.scene
        r = scene.render
        r.resolution_x = r.resolution_y = res
        r.resolution_percentage = 100
        r.threads_mode = "AUTO"
        self.close()  # the previous scene's file
        fd, self.exr = tempfile.mkstemp(suffix=".exr", dir=self.out_dir)
        os.close(fd)
        self.render_scene.setup_output(scene, self.exr)
        self.scene, self.res = scene, res
        self.source = source + _file_hash(self.render_scene.__file__)

    def _pixels(self):
        image = self.bpy.data.images["Render Result"]
        image.save_render(self.exr, scene=self.scene)
        return self.render_scene.load_exr(self.exr, self.res, self.res)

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

    def cycles(self, samples, seed, pixels=True):
        """One timed Cycles render: (image or None, seconds, {})."""
        self.scene.render.engine = "CYCLES"
        self.render_scene.setup_cycles(self.scene, 1, samples, seed)
        seconds, _ = self._render()
        return (self._pixels() if pixels else None), seconds, {}

    def rsm(self, settings, pixels=True):
        """One timed RSM render: (image or None, seconds, {stage: seconds})."""
        self.scene.render.engine = "RSM"
        self.scene.rsm.bounces = 1  # against Cycles with one diffuse bounce
        for key, value in settings.items():
            current = getattr(self.scene.rsm, key)
            if key == "visibility":
                value = VISIBILITY_NAMES[int(value)]
            setattr(self.scene.rsm, key, type(current)(value))
        seconds, line = self._render()
        return (self._pixels() if pixels else None), seconds, parse_stats(line)

    def reference(self, name, samples, cache_dir):
        """The two reference renders (seeds REF_SEEDS), cached with their settings in the
        file name."""
        os.makedirs(cache_dir, exist_ok=True)
        images, seconds = [], []
        for seed in REF_SEEDS:
            tag = (f"ref-{name}-{self.res}px-bounces1-{samples}spp-seed{seed}-"
                   f"blender{self.version.split()[0]}-{self.source}.npz")
            path = os.path.join(cache_dir, tag)
            if os.path.exists(path):
                with np.load(path) as d:
                    images.append(d["image"])
                    seconds.append(float(d["seconds"]))
                print(f"  reference {tag} (cached)", flush=True)
                continue
            image, took, _ = self.cycles(samples, seed)
            np.savez_compressed(path + ".tmp.npz", image=image, seconds=took)
            os.replace(path + ".tmp.npz", path)
            images.append(image)
            seconds.append(took)
            print(f"  reference {tag}: {took:.1f} s", flush=True)
        return images, seconds

    def close(self):
        if getattr(self, "exr", None) and os.path.exists(self.exr):
            os.remove(self.exr)


def collect(args):
    """Render everything; save renders.json (records) and renders.npz (images) in args.out."""
    os.makedirs(args.out, exist_ok=True)
    renderer = Renderer(args.out, args.repeat)
    records, images = [], {}
    meta = {"blender": renderer.version, "res": args.res, "repeat": args.repeat,
            "ref_samples": args.ref_samples, "ref_seeds": list(REF_SEEDS),
            "cycles_spp": list(args.cycles_spp), "scenes": list(args.scene),
            "defaults": rsm_default(renderer.defaults), "smoke": args.smoke,
            "cpus": os.cpu_count(), "load_before": os.getloadavg()[0],
            "started": time.strftime("%Y-%m-%d %H:%M:%S")}
    t_start = time.perf_counter()
    try:
        for name in args.scene:
            print(f"{name} at {args.res}x{args.res}:", flush=True)
            renderer.build(name, args.res)
            refs, ref_seconds = renderer.reference(name, args.ref_samples,
                                                   os.path.join(args.out, "cache"))
            images[f"{name}/ref0"], images[f"{name}/ref1"] = refs
            meta[f"{name}/ref_seconds"] = ref_seconds
            # One warm-up render per engine (kernels, caches), not recorded.
            renderer.cycles(1, SWEEP_SEED, pixels=False)
            renderer.rsm(rsm_default(renderer.defaults), pixels=False)
            sweep = rsm_sweep(renderer.defaults, smoke=args.smoke)
            jobs = [{"scene": name, "method": "rsm", "key": f"{name}/rsm/{i}",
                     "settings": settings, "times": [], "stage_runs": []}
                    for i, settings in enumerate(sweep)]
            jobs += [{"scene": name, "method": "cycles", "key": f"{name}/cycles/{spp}",
                      "cycles_spp": spp, "times": []} for spp in args.cycles_spp]
            # Round robin: each round renders every job once, so that a burst of load from
            # elsewhere slows one run of many settings, not every run of one; the median of
            # the rounds is kept. A round starts with an untimed RSM render: the first RSM
            # render after a long Cycles render was measured up to 2x slower (0.8 s against
            # 0.35 s for the defaults here), which would have been the default's time.
            t0 = time.perf_counter()
            for round_ in range(args.repeat):
                renderer.rsm(rsm_default(renderer.defaults), pixels=False)
                for job in jobs:
                    first = round_ == 0
                    if job["method"] == "cycles":
                        image, seconds, _ = renderer.cycles(job["cycles_spp"], SWEEP_SEED,
                                                            pixels=first)
                    else:
                        image, seconds, stages = renderer.rsm(job["settings"], pixels=first)
                        job["stage_runs"].append(stages)
                    job["times"].append(seconds)
                    if first:
                        images[job["key"]] = image
                print(f"  round {round_ + 1}/{args.repeat}: {len(args.cycles_spp)} Cycles "
                      f"sample counts, {len(sweep)} RSM settings, "
                      f"{time.perf_counter() - t0:.0f} s", flush=True)
            for job in jobs:
                runs = job.pop("stage_runs", None)
                if runs is not None:
                    job["stages"] = {st: statistics.median(r.get(st, math.nan) for r in runs)
                                     for st in STAGES}
            records.extend(jobs)
    finally:
        renderer.close()
    meta["render_seconds"] = time.perf_counter() - t_start
    meta["load_after"] = os.getloadavg()[0]
    with open(os.path.join(args.out, "renders.json"), "w") as f:
        json.dump({"meta": meta, "records": records}, f, indent=1)
    np.savez_compressed(os.path.join(args.out, "renders.npz"), **images)


# ============================================================================ analysis

def _fmt_pct(x):
    return f"{100 * x:.2f} %" if abs(x) < 0.1 else f"{100 * x:.1f} %"


def analyse(out, presets_path, figure_path, readme_path):
    """Metrics, CSV, plots, tables, presets and the printed summary from out/renders.*."""
    with open(os.path.join(out, "renders.json")) as f:
        data = json.load(f)
    meta, records = data["meta"], data["records"]
    with np.load(os.path.join(out, "renders.npz")) as d:
        images = {k: d[k] for k in d.files}
    summary, rows = [], []
    all_presets = None
    # The scene whose figures are published: the Cornell box (a smoke run: its only scene).
    publish = PRESET_SCENE if PRESET_SCENE in meta["scenes"] else meta["scenes"][0]
    for name in meta["scenes"]:
        ref0, ref1 = images[f"{name}/ref0"], images[f"{name}/ref1"]
        ref = 0.5 * (ref0.astype(np.float64) + ref1)
        noise_one = rel_rmse(ref0, ref1) / math.sqrt(2.0)  # one seed
        noise = noise_one / math.sqrt(2.0)                  # their mean
        scene_rows = []
        for rec in records:
            if rec["scene"] != name:
                continue
            img = images[rec["key"]]
            raw = rel_rmse(img, ref)
            row = {"scene": name, "method": rec["method"],
                   "time_s": statistics.median(rec["times"]),
                   "time_min_s": min(rec["times"]), "time_max_s": max(rec["times"]),
                   "runs": len(rec["times"]), "rel_rmse": corrected(raw, noise),
                   "rel_rmse_measured": raw, "ref_noise": noise,
                   "bias": mean_bias(img, ref), "flip": flip_error(img, ref)}
            if rec["method"] == "cycles":
                row["cycles_spp"] = rec["cycles_spp"]
                row["label"] = f"Cycles {rec['cycles_spp']} spp"
            else:
                row.update(rec["settings"])
                row["label"] = describe(rec["settings"])
                for stage in STAGES:
                    row[f"stage_{stage.lower().replace('-', '')}_s"] = rec["stages"].get(stage)
            scene_rows.append(row)
        cyc = sorted((r for r in scene_rows if r["method"] == "cycles"),
                     key=lambda r: r["cycles_spp"])
        rsm = [r for r in scene_rows if r["method"] == "rsm"]
        points = [(r["time_s"], r["rel_rmse"]) for r in rsm]
        front = pareto_front(points)
        for i in front:
            rsm[i]["pareto"] = 1
        default = next(r for r in rsm if all(r[k] == meta["defaults"][k] for k in RSM_KEYS))
        default["default"] = 1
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
        lines = [
            f"{name}, {meta['res']}x{meta['res']}, Blender {meta['blender']}; reference: Cycles "
            f"1 diffuse bounce, {len(meta['ref_seeds'])} seeds x {meta['ref_samples']} spp, "
            f"noise {_fmt_pct(noise)} (errors below are corrected for it)",
            f"  RSM default ({describe(default)}): {default['time_s']:.3f} s, rel RMSE "
            f"{_fmt_pct(default['rel_rmse'])}, bias {100 * default['bias']:+.1f} %, "
            f"FLIP {default['flip']:.3f}",
            f"  Cycles at RSM's error ({how_t}): {t_eq:.3f} s, "
            f"Cycles / RSM time = {t_eq / default['time_s']:.2f}x",
            f"  Cycles at RSM's time ({how_e}): rel RMSE {_fmt_pct(e_eq)}, "
            f"Cycles / RSM error = {e_eq / default['rel_rmse']:.2f}x",
        ]
        which = ("the addon's presets" if name == publish and presets_path
                 else "presets picked on this scene (the addon's come from the Cornell box)")
        lines.append(f"  {which}:")
        for ident, i in picks.items():
            r = rsm[i]
            lines.append(f"    {ident.title():8} {describe(r)}: {r['time_s']:.3f} s, "
                         f"rel RMSE {_fmt_pct(r['rel_rmse'])}")
        summary.extend(lines)
        plot(name, meta, cyc, rsm, front, default, picks, noise,
             os.path.join(out, f"accuracy_{name}.png"),
             "the addon's quality presets" if name == publish and presets_path
             else "quality presets, picked on this front")
        table = markdown_table(name, meta, cyc, rsm, front, default, picks, noise,
                               t_eq, how_t, e_eq, how_e)
        with open(os.path.join(out, f"accuracy_{name}.md"), "w") as f:
            f.write(table)
        if name == publish:
            all_presets = presets_document(name, meta, rsm, picks, noise)
            if figure_path:
                shutil.copyfile(os.path.join(out, f"accuracy_{name}.png"), figure_path)
            if readme_path:
                write_readme_table(readme_path, table)
        rows.extend(scene_rows)
    write_csv(os.path.join(out, "accuracy.csv"), rows)
    if presets_path and all_presets is not None:
        with open(presets_path, "w") as f:
            json.dump(all_presets, f, indent=2)
            f.write("\n")
    minutes = meta.get("render_seconds", 0.0) / 60.0
    summary.append(f"renders took {minutes:.1f} min on {meta['cpus']} CPUs (load average "
                   f"{meta['load_before']:.1f} before, {meta['load_after']:.1f} after); "
                   f"outputs in {out}")
    print("\n".join(summary))
    with open(os.path.join(out, "summary.txt"), "w") as f:
        f.write("\n".join(summary) + "\n")
    return rows


def presets_document(name, meta, rsm, picks, noise):
    """The addon's presets file: settings of each preset, and what it measured."""
    names = {ident: label for ident, label, _ in PRESET_RULES}
    presets = []
    for ident, i in picks.items():
        r = rsm[i]
        presets.append({
            "id": ident, "name": names[ident],
            "settings": {k: r[k] for k in PRESET_KEYS},
            "time_s": round(r["time_s"], 4), "rel_rmse": round(r["rel_rmse"], 5),
            "bias": round(r["bias"], 5), "flip": round(r["flip"], 5),
        })
    return {
        "written_by": "bench/accuracy_vs_time.py (do not edit by hand: re-run it)",
        "scene": name, "resolution": [meta["res"], meta["res"]], "blender": meta["blender"],
        "cpus": meta["cpus"], "measured": meta["started"],
        "reference": f"Cycles, 1 diffuse bounce, {len(meta['ref_seeds'])} x "
                     f"{meta['ref_samples']} spp (noise {100 * noise:.2f} %)",
        "presets": presets,
    }


CSV_COLUMNS = ("scene", "method", "label", "cycles_spp") + RSM_KEYS + (
    "time_s", "time_min_s", "time_max_s", "runs", "rel_rmse", "rel_rmse_measured", "ref_noise",
    "bias", "flip", "pareto", "default", "preset") + tuple(
    f"stage_{s.lower().replace('-', '')}_s" for s in STAGES)


def write_csv(path, rows):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if row.get(k) is None else
                            (f"{row[k]:.6g}" if isinstance(row.get(k), float) else row[k]))
                        for k in CSV_COLUMNS})


def markdown_table(name, meta, cyc, rsm, front, default, picks, noise, t_eq, how_t, e_eq,
                   how_e):
    preset_of = {i: ident.title() for ident, i in picks.items()}
    out = [f"{name}, {meta['res']} x {meta['res']} px, Blender {meta['blender']}, "
           f"{meta['cpus']} CPUs; error against Cycles with one diffuse bounce "
           f"({len(meta['ref_seeds'])} x {meta['ref_samples']} spp, its noise of "
           f"{_fmt_pct(noise)} taken out); time: median of {meta['repeat']} renders.", "",
           f"RSM's default renders in {default['time_s']:.3f} s with {_fmt_pct(default['rel_rmse'])}"
           f" error; Cycles needs {t_eq:.3f} s for that error ({how_t}), "
           f"{t_eq / default['time_s']:.2f}x RSM's time, and reaches {_fmt_pct(e_eq)} in "
           f"RSM's time ({how_e}).", "",
           "| method | settings | time s | rel RMSE | bias | FLIP |",
           "| --- | --- | ---: | ---: | ---: | ---: |"]

    def line(method, label, r):
        out.append(f"| {method} | {label} | {r['time_s']:.3f} | {_fmt_pct(r['rel_rmse'])} | "
                   f"{100 * r['bias']:+.1f} % | {r['flip']:.3f} |")
    shown = sorted(set(front) | {rsm.index(default)}, key=lambda i: rsm[i]["time_s"])
    for i in shown:
        tags = [t for t in (preset_of.get(i), "default" if rsm[i] is default else None,
                            "front" if i in front else None) if t]
        line("RSM " + ", ".join(tags), describe(rsm[i]), rsm[i])
    for r in cyc:
        line("Cycles", f"{r['cycles_spp']} spp", r)
    return "\n".join(out) + "\n"


def write_readme_table(path, table):
    """Replace the text between the README's markers with the table (if the markers exist)."""
    if not os.path.exists(path):
        return
    with open(path) as f:
        text = f.read()
    start, end = text.find(README_BEGIN), text.find(README_END)
    if start < 0 or end < start:
        return
    text = text[:start + len(README_BEGIN)] + "\n" + table + text[end:]
    with open(path, "w") as f:
        f.write(text)


def plot(name, meta, cyc, rsm, front, default, picks, noise, path,
         presets_label="quality presets, picked on this front"):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    fig, ax = plt.subplots(figsize=(8.0, 5.6), dpi=110)
    ax.scatter([r["time_s"] for r in rsm], [100 * r["rel_rmse"] for r in rsm], s=14,
               color="#f4a582", alpha=0.8, label="RSM, each setting measured", zorder=2)
    fr = [rsm[i] for i in front]
    ax.plot([r["time_s"] for r in fr], [100 * r["rel_rmse"] for r in fr], "-o",
            color="#d6604d", lw=2, ms=5, label="RSM, Pareto front of its settings", zorder=3)
    ax.plot([r["time_s"] for r in cyc], [100 * r["rel_rmse"] for r in cyc], "-s",
            color="#2166ac", lw=2, ms=5, label="Cycles, 1 bounce, samples per pixel",
            zorder=3)
    for r in cyc:
        ax.annotate(f"{r['cycles_spp']}", (r["time_s"], 100 * r["rel_rmse"]),
                    textcoords="offset points", xytext=(5, 4), fontsize=8, color="#2166ac")
    ax.plot([default["time_s"]], [100 * default["rel_rmse"]], "*", color="black", ms=15,
            label=f"RSM default ({_fmt_pct(default['rel_rmse'])}, {default['time_s']:.2f} s)",
            zorder=5)
    for n, (ident, i) in enumerate(picks.items()):
        r = rsm[i]
        ax.plot([r["time_s"]], [100 * r["rel_rmse"]], "D", color="#762a83", ms=8, zorder=4,
                label=None if n else presets_label)
        # Below, above, below: neighbouring presets' names do not overlap.
        ax.annotate(ident.title(), (r["time_s"], 100 * r["rel_rmse"]),
                    textcoords="offset points", xytext=(-8, -15) if n % 2 == 0 else (-30, 9),
                    fontsize=9,
                    color="#762a83", fontweight="bold")
    ax.axhline(100 * noise, color="gray", ls="--", lw=1,
               label=f"reference noise {_fmt_pct(noise)} (taken out of every error)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("render time, s (median; export to pixels)")
    ax.set_ylabel("relative RMSE against the Cycles reference")
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g} %"))
    ax.yaxis.set_minor_formatter(FuncFormatter(
        lambda v, _: f"{v:g} %" if f"{v:g}"[0] in "25" else ""))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(FuncFormatter(
        lambda v, _: f"{v:g}" if f"{v:g}".lstrip("0.")[:1] in "25" else ""))
    ax.grid(True, which="both", alpha=0.25)
    ax.set_title(f"{name.replace('_', ' ')}, {meta['res']}x{meta['res']}: error against time "
                 f"(Blender {meta['blender'].split()[0]}, {meta['cpus']} CPUs)", fontsize=11)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


# ============================================================================ main

def parse_args(argv):
    p = argparse.ArgumentParser(prog="accuracy_vs_time.py",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--scene", action="append", help=f"scene name (default: {', '.join(SCENES)})")
    p.add_argument("--res", type=int, help="pixels per side (default 128; --smoke: 32)")
    p.add_argument("--repeat", type=int,
                   help="timed renders per setting, of which the median (default 3; --smoke: 1)")
    p.add_argument("--ref-samples", type=int, default=REF_SAMPLES)
    p.add_argument("--cycles-spp", type=int, nargs="+", default=list(CYCLES_SPP))
    p.add_argument("--out", default=DEFAULT_OUT)
    p.add_argument("--smoke", action="store_true",
                   help="two RSM settings, two Cycles sample counts, tiny reference; "
                        "writes presets, figure and table into --out only")
    p.add_argument("--analyse", metavar="DIR", help="only analyse the renders saved in DIR")
    a = p.parse_args(argv)
    if a.smoke:
        a.res = a.res or 32
        a.repeat = a.repeat or 1
        a.scene = a.scene or ["cornell_spot"]
        if a.cycles_spp == list(CYCLES_SPP):
            a.cycles_spp = [1, 4]
        if a.ref_samples == REF_SAMPLES:
            a.ref_samples = 16
    a.res = a.res or 128
    a.repeat = a.repeat or 3
    a.scene = a.scene or list(SCENES)
    a.out = os.path.abspath(a.out)
    return a


def published_paths(args):
    """Where the presets, the README figure and the README table go."""
    if args.smoke:
        return os.path.join(args.out, "presets.json"), os.path.join(
            args.out, "accuracy_cornell.png"), None
    if PRESET_SCENE not in args.scene:
        return None, None, None
    return PRESETS_JSON, README_FIGURE, README


def _analysis_available():
    try:
        import flip_evaluator  # noqa: F401
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def main():
    args = parse_args(compare.script_args(sys.argv))
    if args.analyse:
        args.out = os.path.abspath(args.analyse)
        with open(os.path.join(args.out, "renders.json")) as f:
            meta = json.load(f)["meta"]
        args.smoke, args.scene = meta["smoke"], meta["scenes"]
        analyse(args.out, *published_paths(args))
        return 0
    collect(args)
    if _analysis_available():
        analyse(args.out, *published_paths(args))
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
