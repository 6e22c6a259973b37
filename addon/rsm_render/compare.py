"""Does RSM match Cycles on this .blend? Render its camera view with both and write a report.

    python -m rsm_render.compare SCENE.blend [--frame N] [--samples N] [--bounces N]
        [--converged] [--denoise] [-o DIR] [--cache DIR]          (a Python with the bpy module)
    blender -b SCENE.blend --python .../rsm_render/compare.py -- [the same options]

It renders the scene camera's view of the frame with RSM (the file's scene.rsm settings) and
with Cycles, by default with the file's own Cycles settings (--samples and --bounces override
them; --converged renders a reference of two seeds, quadrupling the samples until its noise is
under --noise), each once more with direct light only (RSM without its bounce, Cycles with no
bounce) for the direct and indirect errors. --denoise adds Cycles with OpenImageDenoise at as
many samples as fit in RSM's time. DIR (default ./<file name>-rsm-compare) gets:

- report.html: the images side by side with their amplified difference; relative RMSE, bias,
  FLIP and the share of pixels whose display values differ by more than 0.016 (Blender's render
  tests' measure), for the image, its direct and its indirect light; the times and their ratio;
  RSM's render plan (what it skipped and why) and every warning its export raised; notes on
  what the two renders do differently;
- report.json: the same figures (what rsm_render.testing asserts), images.npz: the linear
  images, and the PNGs the page shows.

Cycles renders are cached by the file's content (and of the images it links), the frame, the
settings and the Blender version, in --cache (default $RSM_COMPARE_CACHE, else
~/.cache/rsm_render/compare): a rerun renders only RSM. The figures are those of
metrics.py, which the project's own tests use. Display values are the Standard view's (sRGB),
whatever view transform the file has.

Exit status: 0 the report was written; 2 a render failed; 3 an error in this command; 4 bad
arguments.
"""

import argparse
import hashlib
import html
import json
import math
import os
import sys
import tempfile
import time

if not __package__:  # run by Blender as a script (--python .../compare.py): be the package's
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    __package__ = "rsm_render"  # noqa: A001 (PEP 366: the relative imports below then work)
    import rsm_render  # noqa: F401

import numpy as np  # noqa: E402

from . import metrics  # noqa: E402

# The parts of the Cycles render this command sets, whatever the file says: a full frame
# without compositing, as linear floats.
OUTPUT_FORMAT = {"file_format": "OPEN_EXR", "color_mode": "RGBA", "color_depth": "32",
                 "exr_codec": "ZIP"}
# Changing how references are rendered or stored invalidates the cache: bump this.
CACHE_FORMAT = 1
NOISE_TARGET = 0.01       # --converged: the reference's rel RMSE of noise to reach
MAX_SAMPLES = 4096        # --converged: stop quadrupling here
# --denoise: a cached Cycles + OIDN render counts as "at RSM's time" within this factor.
EQUAL_TIME_TOLERANCE = 1.3
MAX_EQUAL_TIME_RENDERS = 5  # --denoise: at most this many Cycles renders to find that time


class RenderError(Exception):
    """A render that gave no image; the message says which and why."""


def log(message):
    print(f"rsm_render.compare: {message}", file=sys.stderr, flush=True)


def script_args(argv):
    """The command's arguments: after '--' under Blender, else after the program."""
    if "--" in argv:
        return argv[argv.index("--") + 1:]
    return argv[1:]


def parse_args(args):
    p = argparse.ArgumentParser(prog="python -m rsm_render.compare",
                                description=__doc__.split("\n")[0])
    p.add_argument("blend", nargs="?", help="the .blend (under Blender: the file it opened)")
    p.add_argument("--frame", type=int, help="the frame (default: the file's current frame)")
    p.add_argument("--samples", type=int, help="Cycles samples (default: the file's)")
    p.add_argument("--bounces", type=int,
                   help="Cycles' max bounces and RSM's Bounces (default: the file's)")
    p.add_argument("--converged", action="store_true",
                   help="a converged reference: two seeds, samples x4 until the noise is under "
                        "--noise, no denoiser, no adaptive sampling")
    p.add_argument("--noise", type=float, default=NOISE_TARGET,
                   help=f"--converged: the reference's noise to reach (default {NOISE_TARGET})")
    p.add_argument("--max-samples", type=int, default=MAX_SAMPLES,
                   help=f"--converged: at most this many samples (default {MAX_SAMPLES})")
    p.add_argument("--denoise", action="store_true",
                   help="also Cycles + OpenImageDenoise with the samples that fit in RSM's time")
    p.add_argument("-o", "--out", help="the report's folder (default ./NAME-rsm-compare)")
    p.add_argument("--cache", help="the reference cache (default $RSM_COMPARE_CACHE, else "
                                   "~/.cache/rsm_render/compare)")
    a = p.parse_args(args)
    for name in ("frame", "samples", "bounces"):
        value = getattr(a, name)
        if value is not None and value < (0 if name != "samples" else 1):
            p.error(f"--{name} {value}: too small")
    return a


def default_cache():
    if os.environ.get("RSM_COMPARE_CACHE"):
        return os.environ["RSM_COMPARE_CACHE"]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "rsm_render", "compare")


def finite_or_none(value):
    return value if isinstance(value, (int, str)) or (value is not None and math.isfinite(
        value)) else None


# ----------------------------------------------------------------------------- in Blender

class Renderer:
    """Renders the open file's scene with either engine, timed, into linear float images."""

    def __init__(self, bpy, scene, tmp_dir):
        self.bpy, self.scene = bpy, scene
        self.exr = os.path.join(tmp_dir, "render.exr")
        r = scene.render
        self.notes = []
        if r.use_border:
            self.notes.append("The file renders a border; the comparison renders the full frame.")
            r.use_border = False
        r.use_compositing = False
        r.use_sequencer = False
        r.dither_intensity = 0.0
        r.use_file_extension = False
        r.filepath = self.exr
        for key, value in OUTPUT_FORMAT.items():
            setattr(r.image_settings, key, value)
        self.size = (r.resolution_x * r.resolution_percentage // 100,
                     r.resolution_y * r.resolution_percentage // 100)

    def render(self, what):
        """One render with the scene's engine: (image float32 (H, W, 4), seconds)."""
        bpy = self.bpy
        if os.path.exists(self.exr):
            os.remove(self.exr)
        log(f"{what} ({self.size[0]} x {self.size[1]})")
        start = time.perf_counter()
        try:
            bpy.ops.render.render()
        except RuntimeError as error:  # the engine's ERROR reports
            raise RenderError(f"{what}: {str(error).strip()}") from None
        seconds = time.perf_counter() - start  # as an artist waits for it, not the file write
        bpy.data.images["Render Result"].save_render(self.exr, scene=self.scene)
        if not os.path.exists(self.exr):
            raise RenderError(f"{what}: Blender wrote no image")
        image = bpy.data.images.load(self.exr, check_existing=False)
        try:
            width, height = self.size
            if tuple(image.size) != (width, height):
                raise RenderError(f"{what}: the image is {tuple(image.size)}, expected "
                                  f"{(width, height)}")
            pixels = np.empty(width * height * 4, dtype=np.float32)
            image.pixels.foreach_get(pixels)
        finally:
            bpy.data.images.remove(image)
            os.remove(self.exr)
        log(f"{what}: {seconds:.2f} s")
        return pixels.reshape(height, width, 4), seconds


def _hash_file(h, path):
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):  # a shot's .blend can be gigabytes
            h.update(block)


def file_hash(bpy, blend):
    """SHA-256 of the .blend and of every image file it links (not packed), as hex."""
    h = hashlib.sha256()
    _hash_file(h, blend)
    for image in sorted(bpy.data.images, key=lambda i: i.name):
        if image.packed_file is not None or image.source not in ("FILE", "SEQUENCE", "TILED"):
            continue
        path = bpy.path.abspath(image.filepath)
        if os.path.isfile(path):
            h.update(image.name.encode())
            _hash_file(h, path)
    return h.hexdigest()


def has_oidn():
    """Whether this Blender's Cycles has OpenImageDenoise (Debian's 3.4 has not)."""
    import _cycles
    return bool(getattr(_cycles, "with_openimagedenoise", False))


def cycles_settings(scene):
    """What of the scene's Cycles settings the report shows (the denoiser is not read where
    there is none: Blender 3.4 then holds a value its enum does not name)."""
    c = scene.cycles
    return {"samples": c.samples, "adaptive": bool(c.use_adaptive_sampling),
            "max_bounces": c.max_bounces, "diffuse_bounces": c.diffuse_bounces,
            "denoise": bool(c.use_denoising),
            "denoiser": c.denoiser if c.use_denoising and has_oidn() else "",
            "seed": c.seed, "device": c.device}


class Cycles:
    """The Cycles renders of the open file: reference, direct light, OIDN at RSM's time;
    cached by the file's content and the settings."""

    def __init__(self, bpy, renderer, args, content):
        self.bpy, self.renderer, self.args = bpy, renderer, args
        self.scene = renderer.scene
        self.cache_dir = args.cache or default_cache()
        self.content = content
        self.notes = []
        self.rendered = []  # what was rendered now (not from the cache)
        self.reference_seeds = []  # the Cycles seeds of the reference, once rendered
        self.file_settings = cycles_settings(self.scene)  # before any render changes them
        self.has_oidn = has_oidn()
        if self.file_settings["denoise"] and not self.has_oidn:
            self.notes.append("Cycles' denoiser is on in the file, but this Blender is built "
                              "without OpenImageDenoise: its Cycles renders are not denoised.")

    def _set(self, samples=None, bounces=None, seed=None, denoise=None, adaptive=None):
        scene = self.scene
        scene.render.engine = "CYCLES"
        c = scene.cycles
        if samples is not None:
            c.samples = samples
        if bounces is not None:
            c.max_bounces = bounces
        if seed is not None:
            c.seed = seed
            c.use_animated_seed = False
        if adaptive is not None:
            c.use_adaptive_sampling = adaptive
        if denoise is not None:
            c.use_denoising = denoise
            if denoise:
                c.denoiser = "OPENIMAGEDENOISE"
        if c.use_denoising and not self.has_oidn:  # said once, in __init__
            c.use_denoising = False

    def _key(self, kind, settings, applied=None):
        parts = dict(kind=kind, content=self.content, settings=settings, applied=applied,
                     frame=self.scene.frame_current, size=self.renderer.size,
                     blender=self.bpy.app.version_string, format=CACHE_FORMAT)
        return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:24]

    def _cached(self, kind, what, settings, **set_args):
        """(image, seconds, cycles settings, from_cache) of one Cycles render: ``settings``
        those of the file it starts from, ``set_args`` what _set changes of them."""
        path = os.path.join(self.cache_dir, f"{kind}-{self._key(kind, settings, set_args)}.npz")
        if os.path.exists(path):
            with np.load(path, allow_pickle=False) as d:
                log(f"{what}: from the cache ({path})")
                return (d["image"], float(d["seconds"]), json.loads(str(d["settings"])), True)
        self._set(**set_args)
        used = cycles_settings(self.scene)
        image, seconds = self.renderer.render(what)
        os.makedirs(self.cache_dir, exist_ok=True)
        tmp = f"{path}.{os.getpid()}.tmp.npz"
        np.savez_compressed(tmp, image=image, seconds=seconds, settings=json.dumps(used))
        os.replace(tmp, path)
        self.rendered.append(what)
        return image, seconds, used, False

    def reference(self):
        """{'image', 'direct', 'seconds', 'direct_seconds', 'settings', 'cached', 'noise'}."""
        a = self.args
        base = self.file_settings
        samples = a.samples or base["samples"]
        bounces = base["max_bounces"] if a.bounces is None else a.bounces
        if not a.converged:
            self.reference_seeds = [base["seed"]]
            settings = dict(base, samples=samples, max_bounces=bounces)
            image, seconds, used, cached = self._cached(
                "reference", f"Cycles, the file's settings ({samples} samples)", settings,
                samples=samples, bounces=bounces)
            direct, direct_seconds, _, direct_cached = self._cached(
                "direct", f"Cycles, direct light only ({samples} samples)", settings,
                samples=samples, bounces=0)
            noise = None
        else:
            self.reference_seeds = [1, 2]
            while True:
                settings = dict(base, samples=samples, max_bounces=bounces, adaptive=False,
                                denoise=False)
                seeds = []
                for seed in (1, 2):
                    seeds.append(self._cached(
                        f"converged{seed}", f"Cycles, converged reference: seed {seed}, "
                        f"{samples} samples", settings, samples=samples, bounces=bounces,
                        seed=seed, denoise=False, adaptive=False))
                # Two seeds' mean has the noise of one over sqrt 2, one is rel_rmse / sqrt 2.
                noise = metrics.rel_rmse(seeds[0][0], seeds[1][0]) / 2.0
                log(f"converged reference at {samples} samples: noise {100 * noise:.2f} %")
                if noise <= a.noise or samples * 4 > a.max_samples:
                    break
                samples *= 4
            if noise > a.noise:
                self.notes.append(f"The converged reference stopped at {samples} samples "
                                  f"with {100 * noise:.2f} % noise, above --noise "
                                  f"({100 * a.noise:.2f} %): {4 * samples} samples would pass "
                                  f"--max-samples ({a.max_samples}).")
            image = (seeds[0][0] + seeds[1][0]) * np.float32(0.5)
            seconds = seeds[0][1] + seeds[1][1]
            used = seeds[0][2]
            cached = seeds[0][3] and seeds[1][3]
            direct, direct_seconds, _, direct_cached = self._cached(
                "direct", f"Cycles, direct light only ({samples} samples)", settings,
                samples=samples, bounces=0, seed=1, denoise=False, adaptive=False)
        return {"image": image, "direct": direct, "seconds": seconds,
                "direct_seconds": direct_seconds, "settings": used,
                "cached": bool(cached and direct_cached), "noise": noise}

    def at_time(self, seconds):
        """Cycles + OIDN with the samples that take about ``seconds``, or None without OIDN:
        (image, seconds, settings, cached, samples). Each render's time is kept beside the
        cache, so a rerun takes the render nearest RSM's time without rendering."""
        if not self.has_oidn:
            self.notes.append("--denoise: this Blender is built without OpenImageDenoise; "
                              "there is no Cycles + OIDN render.")
            return None
        # Another seed than the reference's: renders that share their first samples would make
        # the error look smaller than it is.
        seed = max(self.reference_seeds) + 1
        base = dict(self.file_settings, adaptive=False, denoise=True,
                    denoiser="OPENIMAGEDENOISE", seed=seed)
        bounces = base["max_bounces"] if self.args.bounces is None else self.args.bounces
        index = os.path.join(self.cache_dir, f"oidn-times-{self._key('oidn-times', base)}.json")
        times, results = {}, {}
        if os.path.exists(index):
            with open(index) as f:
                times = {int(k): v for k, v in json.load(f).items()}

        def render(samples):
            result = self._cached("oidn", f"Cycles + OIDN, {samples} samples",
                                  dict(base, samples=samples, max_bounces=bounces),
                                  samples=samples, bounces=bounces, seed=seed, denoise=True,
                                  adaptive=False)
            times[samples] = result[1]
            results[samples] = result + (samples,)
            os.makedirs(self.cache_dir, exist_ok=True)
            with open(index, "w") as f:
                json.dump(times, f)

        def off(samples):  # how far a render's time is from RSM's, as a log ratio
            return abs(math.log(times[samples] / seconds))

        tolerance = math.log(EQUAL_TIME_TOLERANCE)
        near = [s for s in times if off(s) <= tolerance]
        if near:
            best = min(near, key=off)
            render(best)
            return results[best]
        # Time is about fixed + per_sample x samples: one sample, a proportional guess, then
        # the samples where the line through the last two renders meets RSM's time.
        tried = [1]
        render(1)
        guess = max(2, int(round(seconds / times[1])))
        for _ in range(MAX_EQUAL_TIME_RENDERS - 1):
            if guess in tried:
                break
            tried.append(guess)
            render(guess)
            if off(guess) <= tolerance:
                break
            (s0, s1) = tried[-2:]
            per_sample = (times[s1] - times[s0]) / (s1 - s0)
            if per_sample > 0.0:
                guess = max(1, int(round(s1 + (seconds - times[s1]) / per_sample)))
            else:  # timing noise (the first denoised render sets OIDN up): proportional
                guess = max(1, int(round(s1 * seconds / times[s1])))
        return results[min(tried, key=off)]


def render_rsm(renderer, indirect):
    from . import engine
    scene = renderer.scene
    scene.render.engine = "RSM"
    scene.rsm.indirect = indirect
    what = "RSM" if indirect else "RSM, direct light only"
    image, seconds = renderer.render(what)
    timing = dict(engine.last_timing)
    stats = (engine.stats_line(timing["export"], timing["stats"], timing["handback"]) + " | "
             + engine.plan_summary(timing["plan"]))  # the engine's own stats line
    return {"image": image, "seconds": seconds, "timing": timing,
            "warnings": list(engine.last_warnings), "stats_line": stats}


def rsm_settings(scene):
    from . import props
    return {name: getattr(scene.rsm, name) for name in props.USER_SETTINGS}


def run(args):
    """Render, compare and write the report; returns the report's dict (report.json)."""
    import bpy
    import rsm_render

    blend = os.path.abspath(args.blend) if args.blend else bpy.data.filepath
    if not blend:
        raise SystemExit("rsm_render.compare: give the .blend to compare")
    if not os.path.isfile(blend):
        raise SystemExit(f"rsm_render.compare: {blend}: no such file")
    if os.path.abspath(bpy.data.filepath or "") != blend:
        bpy.ops.wm.open_mainfile(filepath=blend)
    rsm_render.register()
    scene = bpy.context.scene
    if args.frame is not None:
        scene.frame_set(args.frame)
    if scene.camera is None:
        raise SystemExit(f"rsm_render.compare: scene '{scene.name}' of {blend} has no camera")
    out = os.path.abspath(args.out or f"{os.path.splitext(os.path.basename(blend))[0]}"
                                      "-rsm-compare")
    os.makedirs(out, exist_ok=True)
    content = file_hash(bpy, blend)
    file_engine = scene.render.engine
    view = scene.view_settings.view_transform
    if args.bounces is not None:  # like with like: RSM's diffuse bounces as Cycles' max
        scene.rsm.bounces = max(1, min(args.bounces, 16))
    file_rsm = rsm_settings(scene)  # before the renders change scene.rsm.indirect

    with tempfile.TemporaryDirectory(prefix="rsm-compare-") as tmp:
        renderer = Renderer(bpy, scene, tmp)
        cycles = Cycles(bpy, renderer, args, content)
        reference = cycles.reference()
        rsm = render_rsm(renderer, True)
        rsm_direct = render_rsm(renderer, False)
        oidn = cycles.at_time(rsm["seconds"]) if args.denoise else None

    notes = renderer.notes + cycles.notes
    if not file_rsm["indirect"]:
        notes.append("The file turns RSM's indirect light off; the comparison renders it on.")
    if view != "Standard":
        notes.append(f"The file's view transform is {view}; the display values compared are "
                     "the Standard view's (sRGB), as in the project's tests.")
    bounces = min(reference["settings"]["max_bounces"], reference["settings"]["diffuse_bounces"])
    if bounces != file_rsm["bounces"]:
        notes.append(f"Cycles renders up to {bounces} diffuse bounces, RSM up to "
                     f"{file_rsm['bounces']} (its Bounces setting; --bounces N sets both).")
    if reference["settings"]["denoise"]:
        notes.append("The Cycles reference is denoised (the file's setting): the denoiser's "
                     "errors are in the reference.")

    images = {"rsm": rsm["image"], "cycles": reference["image"],
              "rsm_direct": rsm_direct["image"], "cycles_direct": reference["direct"]}
    images["rsm_indirect"] = images["rsm"] - images["rsm_direct"]
    images["cycles_indirect"] = images["cycles"] - images["cycles_direct"]
    figures = {"image": metrics.compare(images["rsm"], images["cycles"]),
               "direct": metrics.compare(images["rsm_direct"], images["cycles_direct"]),
               "indirect": metrics.compare(images["rsm_indirect"], images["cycles_indirect"])}
    times = {"rsm": rsm["seconds"], "rsm_direct": rsm_direct["seconds"],
             "cycles": reference["seconds"], "cycles_direct": reference["direct_seconds"],
             "ratio": reference["seconds"] / rsm["seconds"]}
    oidn_info = None
    if oidn is not None:
        image, seconds, used, cached, samples = oidn
        images["cycles_oidn"] = image
        figures["cycles_oidn"] = metrics.compare(image, reference["image"])
        times["cycles_oidn"] = seconds
        oidn_info = {"samples": samples, "seconds": seconds, "cached": cached, "settings": used}
    np.savez_compressed(os.path.join(out, "images.npz"), **images)

    report = {
        "blend": blend, "content_sha256": content, "scene": scene.name,
        "frame": scene.frame_current, "size": list(renderer.size),
        "blender": bpy.app.version_string, "file_engine": file_engine,
        "figures": {k: {m: finite_or_none(v) for m, v in f.items()} for k, f in figures.items()},
        "times": times, "rsm_stages": rsm["timing"].get("stats", {}),
        "rsm_stats_line": rsm["stats_line"], "rsm_settings": file_rsm,
        "cycles": {"file": cycles.file_settings, "reference": reference["settings"],
                   "converged": bool(args.converged), "noise": reference["noise"],
                   "cached": reference["cached"], "rendered_now": cycles.rendered},
        "cycles_oidn": oidn_info,
        "plan": rsm["timing"].get("plan", []), "warnings": rsm["warnings"], "notes": notes,
        "plan_notes": plan_notes(rsm["timing"].get("stats", {})),
        "flip_available": metrics.flip_available(),
        "report": os.path.join(out, "report.html"), "images": os.path.join(out, "images.npz"),
    }
    write_pngs(images, out)
    with open(os.path.join(out, "report.json"), "w") as f:
        json.dump(report, f, indent=1, default=str)
    write_html(report, out)
    return report


# ----------------------------------------------------------------------------- the page

# Rows of the page: (label, RSM image, Cycles image, figures key).
ROWS = (("Image", "rsm", "cycles", "image"),
        ("Direct light", "rsm_direct", "cycles_direct", "direct"),
        ("Indirect light (image less direct light)", "rsm_indirect", "cycles_indirect",
         "indirect"),
        ("Cycles + OIDN at RSM's time, against the reference", "cycles_oidn", "cycles",
         "cycles_oidn"))
FIGURE_LABELS = (("rel_rmse", "rel RMSE", "{:.2%}"), ("bias", "bias", "{:+.2%}"),
                 ("flip", "FLIP", "{:.3f}"),
                 ("fail_share", f"pixels off by > {metrics.FAIL_DIFF}", "{:.2%}"))


def write_pngs(images, out):
    for key, a, b, _ in ROWS:
        if a not in images:
            continue
        for name in (a, b):
            metrics.write_png(metrics.display8(images[name]), os.path.join(out, f"{name}.png"))
        metrics.write_png(metrics.difference8(images[a], images[b]),
                          os.path.join(out, f"{a}-diff.png"))


def format_figure(value, fmt):
    return "n/a" if value is None else fmt.format(value)


STYLE = ("body{font-family:sans-serif;background:#222;color:#ddd;margin:16px}"
         "img{image-rendering:pixelated;width:320px;margin:2px}table{border-collapse:collapse}"
         "td.images{white-space:nowrap}"
         "td,th{padding:4px 8px;border-bottom:1px solid #444;text-align:left;vertical-align:top}"
         "figure{display:inline-block;margin:0}.warn{color:#fc6}code{color:#9cf}")


def _fig(figures, metric):
    fmt = next(f for m, _, f in FIGURE_LABELS if m == metric)
    return format_figure(figures[metric], fmt)


def _summary(report):
    t, head, cycles = report["times"], report["figures"]["image"], report["cycles"]
    ref = cycles["reference"]
    how = "converged reference" if cycles["converged"] else "the file's Cycles settings"
    return (f"<p>RSM is <b>{_fig(head, 'rel_rmse')}</b> from Cycles (rel RMSE), bias "
            f"<b>{_fig(head, 'bias')}</b>, FLIP <b>{_fig(head, 'flip')}</b>, "
            f"<b>{_fig(head, 'fail_share')}</b> of pixels off by more than {metrics.FAIL_DIFF} "
            f"in display value. RSM took <b>{t['rsm']:.2f} s</b>, Cycles "
            f"<b>{t['cycles']:.2f} s</b> ({ref['samples']} samples, {how}"
            + (f", noise {cycles['noise']:.2%}" if cycles["noise"] is not None else "")
            + (", from the cache" if cycles["cached"] else "")
            + f"): <b>{t['ratio']:.1f}x</b> RSM's time.</p>")


def _images(report):
    fig = report["figures"]
    parts = ["<h2>Images</h2><table>"]
    for label, a, b, key in ROWS:
        if key not in fig:
            continue
        names = ("Cycles + OIDN", "Cycles reference") if key == "cycles_oidn" else ("RSM", "Cycles")
        figs = "<br>".join(f"{lab} = {_fig(fig[key], m)}" for m, lab, _ in FIGURE_LABELS)
        imgs = "".join(f"<figure><img src='{src}.png' alt='{cap}'><figcaption>{cap}"
                       "</figcaption></figure>"
                       for src, cap in ((a, names[0]), (b, names[1]),
                                        (f"{a}-diff", f"|difference| x {metrics.AMPLIFY:g}")))
        parts.append(f"<tr><td><b>{html.escape(label)}</b><br>{figs}</td>"
                     f"<td class='images'>{imgs}</td></tr>")
    parts.append(f"</table><p>Display values: the Standard view (sRGB, clamped), 8 bits; the "
                 f"difference is of those values, amplified {metrics.AMPLIFY:g}x. Rel RMSE: "
                 "RMSE over pixels and RGB of the linear images over the Cycles image's mean; "
                 "bias: the mean's ratio less one; FLIP: mean LDR-FLIP of the sRGB images. "
                 "Direct light: RSM without its bounce, Cycles with no bounce; indirect light: "
                 "each engine's image less its direct light"
                 + ("" if report["flip_available"] else " (n/a: this Python has no "
                    "flip-evaluator; <code>pip install flip-evaluator</code>)") + ".</p>")
    return parts


def _times(report):
    t, cycles = report["times"], report["cycles"]
    ref = cycles["reference"]
    rows = [("RSM", t["rsm"], report["rsm_stats_line"]),
            ("RSM, direct light only", t["rsm_direct"], ""),
            (f"Cycles ({ref['samples']} samples, {ref['max_bounces']} bounces"
             + (f", {ref['denoiser']}" if ref["denoise"] else "") + ")", t["cycles"],
             "from the cache" if cycles["cached"] else "rendered now"),
            ("Cycles, direct light only", t["cycles_direct"], "")]
    oidn = report["cycles_oidn"]
    if oidn:
        rows.append((f"Cycles + OIDN ({oidn['samples']} samples)", oidn["seconds"],
                     "from the cache" if oidn["cached"] else "rendered now"))
    e = html.escape
    return (["<h2>Times</h2><table><tr><th>render</th><th>seconds</th><th></th></tr>"]
            + [f"<tr><td>{e(a)}</td><td>{s:.3f}</td><td>{e(c)}</td></tr>" for a, s, c in rows]
            + [f"</table><p>Cycles / RSM: {t['ratio']:.2f}x (the wall time of "
               "<code>bpy.ops.render.render</code>, export to pixels, without writing the "
               "image, in one Blender).</p>"])


def plan_notes(stats):
    """What the plan said of the bounces, the world and the emitters (the core's reasons)."""
    return [f"{label}: {stats[key]}" for label, key in (("Bounces", "bounce_reason"),
                                                       ("World", "world_reason"),
                                                       ("Emitters", "emit_reason"))
            if stats.get(key)]


def _plan(report):
    def yes(flag):
        return "yes" if flag else "no"
    return (["<h2>RSM's render plan</h2><table><tr><th>light</th><th>direct</th>"
             "<th>shadow views</th><th>bounce</th><th>skipped</th></tr>"]
            + [f"<tr><td>{html.escape(str(p['light']))}</td><td>{yes(p['direct'])}</td>"
               f"<td>{p['shadow_views']}</td><td>{yes(p['gather'])}</td>"
               f"<td>{html.escape(p['reason'] or '-')}</td></tr>" for p in report["plan"]]
            + ["</table>"]
            + [f"<p>{html.escape(n)}</p>" for n in report.get("plan_notes", [])])


def _differences(report):
    items = [("warn", w) for w in report["warnings"]] + [("", n) for n in report["notes"]]
    body = ("<ul>" + "".join(f"<li class='{c}'>{html.escape(m)}</li>" for c, m in items)
            + "</ul>" if items else "<p>The export raised no warning.</p>")
    return ["<h2>What RSM renders differently in this file</h2>", body]


def _settings(report):
    rows = (("RSM (scene.rsm)", report["rsm_settings"]),
            ("Cycles reference", report["cycles"]["reference"]),
            ("Cycles in the file", report["cycles"]["file"]))
    return (["<h2>Settings</h2><table>"]
            + [f"<tr><td>{label}</td><td><code>{html.escape(json.dumps(values))}</code></td>"
               "</tr>" for label, values in rows]
            + ["</table><p>Figures: <code>report.json</code>; linear images: "
               "<code>images.npz</code>.</p>"])


def write_html(report, out):
    """The report's page, report.html in ``out`` beside the PNGs write_pngs wrote."""
    e = html.escape
    name = e(os.path.basename(report["blend"]))
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>RSM against Cycles: "
             f"{name}</title><style>{STYLE}</style></head><body>",
             f"<h1>RSM against Cycles: {name}</h1>",
             f"<p>Scene '{e(report['scene'])}', frame {report['frame']}, "
             f"{report['size'][0]} x {report['size'][1]} px, Blender {e(report['blender'])}. "
             f"<code>{e(report['blend'])}</code></p>", _summary(report)]
    for section in (_images, _times, _plan, _differences, _settings):
        parts += section(report)
    parts.append("</body></html>\n")
    with open(os.path.join(out, "report.html"), "w") as f:
        f.write("".join(parts))


def main(argv=None):
    """The command line; returns the exit status."""
    try:
        args = parse_args(script_args(sys.argv if argv is None else argv))
    except SystemExit as exit_:
        return 4 if exit_.code else 0
    try:
        import bpy  # noqa: F401
    except ImportError:
        print("rsm_render.compare needs Blender: run it with a Python that has the bpy module "
              "(pip install bpy) or as blender -b SCENE.blend --python compare.py -- ...",
              file=sys.stderr)
        return 3
    try:
        report = run(args)
    except RenderError as error:
        print(f"rsm_render.compare: RENDER FAILED: {error}", file=sys.stderr)
        return 2
    except SystemExit as exit_:
        print(exit_.code, file=sys.stderr)
        return 4
    head = report["figures"]["image"]
    log(f"rel RMSE {head['rel_rmse']:.4f}, bias {head['bias']:+.4f}, FLIP "
        f"{format_figure(head['flip'], '{:.4f}')}, display share {head['fail_share']:.4f}; "
        f"RSM {report['times']['rsm']:.2f} s, Cycles {report['times']['cycles']:.2f} s "
        f"({report['times']['ratio']:.1f}x)")
    print(f"Report: {report['report']}", flush=True)
    return 0


if __name__ == "__main__":
    status = 3
    try:
        status = main()
    except BaseException:
        import traceback
        traceback.print_exc()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)  # the bpy module can hang in its exit handlers; Blender needs the status
