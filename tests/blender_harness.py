"""Run test renders in Blender subprocesses, cache the Cycles references, compare images.

Used by the tests (run in the venv that has pytest); it never imports bpy itself. Each render
is one Blender process running ``tests/blender/render_scene.py`` (a crash or a leak in one
render cannot touch another). Cycles references are cached in ``tests/.cache`` under a key
made of everything that determines them (scene, resolution, bounces, samples, seed, the
Blender version, and hashes of scenes.py and render_scene.py), and in memory for the
session. The references the suite uses are also kept in the repository, in
``tests/references`` (as Blender keeps its render tests' reference images), under the same
names: a clean clone renders only those whose key has changed (a scene, a script or a Blender
version changed), and the suite stays within its time on two cores.

Also a command line for measurements that are reports, not tests:
    python tests/blender_harness.py noise         # Cycles reference noise and times
    python tests/blender_harness.py lights        # Cycles' spot/point/area/sun units
and for the stored references:
    python tests/blender_harness.py store         # after a whole run of the suite: copy the
                                                  # references it used into tests/references
                                                  # and drop the ones it no longer uses
"""

import argparse
import functools
import hashlib
import importlib.util
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from dataclasses import dataclass, field

import numpy as np

TESTS = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(TESTS)
if os.path.join(REPO, "addon") not in sys.path:  # run as a script, or from bench/ and tools/
    sys.path.insert(0, os.path.join(REPO, "addon"))

from rsm_render import metrics  # noqa: E402 (needs the path above; no bpy)
SCRIPT = os.path.join(TESTS, "blender", "render_scene.py")
SCENES = os.path.join(TESTS, "blender", "scenes.py")
# The world-lit scenes, the Sky Texture's and the Principled BSDF's: a file and a script of
# their own each (SCENE_FILES), so that adding one leaves the cache keys of scenes.py's
# references (which hash scenes.py and render_scene.py) as they are.
WORLD_SCRIPT = os.path.join(TESTS, "blender", "render_world_scene.py")
WORLD_SCENES = os.path.join(TESTS, "blender", "world_scenes.py")
SKY_SCRIPT = os.path.join(TESTS, "blender", "render_sky_scene.py")
SKY_SCENES = os.path.join(TESTS, "blender", "sky_scenes.py")
MATERIAL_SCRIPT = os.path.join(TESTS, "blender", "render_material_scene.py")
MATERIAL_SCENES = os.path.join(TESTS, "blender", "material_scenes.py")
MANY_SCRIPT = os.path.join(TESTS, "blender", "render_many_light_scene.py")
MANY_SCENES = os.path.join(TESTS, "blender", "many_light_scenes.py")
MANY_LAYOUT = os.path.join(TESTS, "many_light_layout.py")
PROGRAM_SCRIPT = os.path.join(TESTS, "blender", "render_program_scene.py")
PROGRAM_SCENES = os.path.join(TESTS, "blender", "program_scenes.py")
RELIEF_SCRIPT = os.path.join(TESTS, "blender", "render_relief_scene.py")
RELIEF_SCENES = os.path.join(TESTS, "blender", "relief_scenes.py")
CACHE_DIR = os.path.join(TESTS, ".cache")
REFERENCE_DIR = os.path.join(TESTS, "references")
# The references this run of the suite used, one file name a line (for `store`).
USED_LIST = os.path.join(TESTS, "out", "references_used.txt")
OUT_DIR = os.path.join(TESTS, "out")
FIGURES = os.path.join(OUT_DIR, "figures.txt")

RES = 256

# The scenes Blender 3.4 renders at 128 x 128 (Blender 4.5, the primary, at RES), both engines:
# the world-lit ones, whose Cycles references at 0 and 1 bounce are among the suite's slowest; a
# quarter of the pixels at the same samples keeps each pixel's noise, and the errors measured
# are the same ones, for a third to a quarter of the time. Not the Cornell box lit by its
# emissive quad: its error is mostly the lamp's edge pixels, twice the image's share at half
# the resolution (5.2 % at 128 x 128, over the 5 %, against 2.0 % at 256).
SCENE_RES = {("blender3", scene): 128 for scene in ("world_suzanne", "world_hdri", "sky_room",
                                                   "sky_suzanne", "sky_suzanne_no_sun",
                                                   "sky_suzanne_preetham")}


def res_for(blender, scene):
    """The resolution a scene's comparisons render at in one Blender (SCENE_RES, else RES)."""
    return SCENE_RES.get((blender, scene), RES)

# A Blender's name in BLENDERS -> its id in test names and in tests/figures.json.
BLENDER_IDS = {"bpy": "bpy-4.5", "blender3": "blender-3.4"}

# Cycles samples per pixel for the references, by (scene, max_bounces): enough for about 1 %
# rel RMSE of noise in the direct-light references (each case's reference_noise in
# tests/figures.json, measured with ``python tests/blender_harness.py noise``, which writes it
# there). The bounce-1 references miss the 1 % aim: reaching it would take 1.5 to 3 times their
# samples and double the time of the whole suite, and their tests compare errors several times
# their noise (errors add in quadrature) and region means, where that noise averages out.
CYCLES_SAMPLES = {
    ("cornell_spot", 0): 64,
    ("cornell_point", 0): 32,
    ("sun_room", 0): 128,
    ("cornell_area", 0): 128,
    ("cornell_spot", 1): 512,
    ("sun_room", 1): 512,
    ("cornell_spot", 4): 512,
    ("sun_room", 4): 512,
    ("thin_wall_10cm", 1): 256,
    ("thin_wall_1cm", 1): 256,
    ("world_suzanne", 0): 512,
    ("world_hdri", 0): 256,
    ("cornell_emitter", 0): 256,
    ("sky_room", 0): 1024,
    # The world's and the emitters' bounce: their noise (tests/figures.json) is taken out of the
    # error in quadrature, as the target asks. The sky room's bounce reaches a wall
    # through the window, a small share of a path's directions: 4.6 % noise at 1024 samples.
    ("world_suzanne", 1): 256,
    ("world_hdri", 1): 256,
    ("cornell_emitter", 1): 256,
    ("sky_room", 1): 1024,
    # The Sky Texture (sky_scenes.py): the Nishita sun's shadow and the skies' light, as
    # world_hdri's.
    ("sky_suzanne", 0): 256,
    ("sky_suzanne", 1): 256,
    ("sky_suzanne_no_sun", 0): 256,
    ("sky_suzanne_preetham", 0): 256,
    # The Principled BSDF (material_scenes.py): the spheres' references at 1024 samples, so
    # that their noise (two seeds, taken out) is a tenth of the sharpest highlight's error.
    ("cornell_principled", 1): 512,
    ("spheres_spot", 0): 1024,
    ("spheres_sun", 0): 1024,
    # Many lights (many_light_scenes.py): 400 equal lights, which Cycles without its light
    # tree picks alike; their noise (two seeds, 11 %) is taken out of the error as the world's
    # is. Not cornell_strong_400: picking the strong light once in 401 leaves 110 % noise at
    # 256 samples (its check is the core's, tests/test_core_many_lights.py).
    ("cornell_many_400", 1): 256,
    # Material programs (program_scenes.py): flat tiles in a hard sun, whose only noise is the
    # pixel filter's over the textures.
    ("node_materials", 0): 256,
    ("node_materials_relief", 0): 256,
    # Normal maps, bumps and alpha (relief_scenes.py): direct light, the noise taken out.
    ("relief_normal", 0): 512,
    ("relief_bump", 0): 512,
    ("relief_alpha", 0): 512,
}


@functools.lru_cache(maxsize=None)
def scene_names(path):
    """The scenes a scene file builds (its build_<name> functions), read without bpy."""
    import re  # noqa: PLC0415
    with open(path) as f:
        return frozenset(re.findall(r"^def build_(\w+)\(", f.read(), re.M))


# The scene files beside scenes.py: each with the script that renders its scenes and the files
# its references' keys hash, by the names the keys give them (so that the keys stay as they
# were when each file came).
SCENE_FILES = (
    (WORLD_SCENES, WORLD_SCRIPT, {"world_scenes": WORLD_SCENES, "world_script": WORLD_SCRIPT}),
    # They use world_scenes.py's Suzanne: keyed by both.
    (SKY_SCENES, SKY_SCRIPT, {"world_scenes": WORLD_SCENES, "sky_scenes": SKY_SCENES,
                              "sky_script": SKY_SCRIPT}),
    (MATERIAL_SCENES, MATERIAL_SCRIPT, {"material_scenes": MATERIAL_SCENES,
                                        "material_script": MATERIAL_SCRIPT}),
    # They use scenes.py's Cornell room and many_light_layout.py's positions: keyed by both.
    (MANY_SCENES, MANY_SCRIPT, {"many_light_scenes": MANY_SCENES,
                                "many_light_layout": MANY_LAYOUT, "many_script": MANY_SCRIPT}),
    # The material programs' node chains (program_scenes.py).
    (PROGRAM_SCENES, PROGRAM_SCRIPT, {"program_scenes": PROGRAM_SCENES,
                                      "program_script": PROGRAM_SCRIPT,
                                      "relief_script": RELIEF_SCRIPT}),
    (RELIEF_SCENES, RELIEF_SCRIPT, {"relief_scenes": RELIEF_SCENES,
                                    "relief_script": RELIEF_SCRIPT}),
)


def scene_file(scene):
    """(script, keyed files) of the scene file beside scenes.py that builds `scene`, or None
    for a scene of scenes.py (rendered by render_scene.py)."""
    for path, script, keyed in SCENE_FILES:
        if scene in scene_names(path):
            return script, keyed
    return None


def _find_blenders():
    found = {}
    if importlib.util.find_spec("bpy") is not None:
        found["bpy"] = [sys.executable, SCRIPT, "--"]
    program = shutil.which("blender")
    if program:
        found["blender3"] = [program, "-b", "--factory-startup", "--python-exit-code", "3",
                             "--python", SCRIPT, "--"]
    return found


# name -> command prefix that runs render_scene.py; the arguments follow.
BLENDERS = _find_blenders()


def script_command(blender, script, *args):
    """The command that runs another script in one of BLENDERS, its arguments after '--' as
    render_scene.py takes them (the script reads what follows sys.argv's '--')."""
    if blender not in BLENDERS:
        raise RuntimeError(f"Blender {blender!r} is not installed here (have {list(BLENDERS)})")
    if blender == "bpy":
        return [BLENDERS["bpy"][0], script, "--", *args]
    return [BLENDERS[blender][0], "-b", "--factory-startup", "--python-exit-code", "3",
            "--python", script, "--", *args]


# How a check script run by run_script starts, in a Blender: `repo` and `out` from its command
# line, an empty scene (the factory startup's own, or Blender's emptied), the add-on
# registered, its core and export modules imported.
ADDON_SCRIPT_HEAD = textwrap.dedent('''
    import json, math, os, sys
    import bpy
    import numpy as np
    repo, out = sys.argv[sys.argv.index("--") + 1:]
    sys.path[:0] = [os.path.join(repo, "addon")]
    if "--factory-startup" not in sys.argv:
        bpy.ops.wm.read_factory_settings(use_empty=True)
    import rsm_render
    from rsm_render import core, export
    rsm_render.register()
''')


def run_script(blender, tmp_path, text, out_name):
    """Write `text` as a script into tmp_path and run it in one of BLENDERS with the
    repository and tmp_path / out_name after '--' (what ADDON_SCRIPT_HEAD reads); return that
    path once the script has exited with 0, fail with the end of its output otherwise."""
    script = tmp_path / (os.path.splitext(out_name)[0] + "_check.py")
    script.write_text(text)
    out = tmp_path / out_name
    run = subprocess.run(script_command(blender, str(script), REPO, str(out)),
                         capture_output=True, text=True, timeout=300, cwd=REPO)
    assert run.returncode == 0, (run.stdout + run.stderr)[-4000:]
    return out


@functools.lru_cache(maxsize=None)
def blender_version(blender):
    """The version string of a Blender, e.g. '4.5.17 LTS' (asked once per session)."""
    if blender == "bpy":
        cmd = [BLENDERS["bpy"][0], "-c",
               "import os, bpy; print('VERSION=' + bpy.app.version_string, flush=True); "
               "os._exit(0)"]
    else:
        cmd = [BLENDERS[blender][0], "-b", "--factory-startup", "--python-expr",
               "import bpy; print('VERSION=' + bpy.app.version_string)"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout
    for line in out.splitlines():
        if line.startswith("VERSION="):
            return line[len("VERSION="):].strip()
    raise RuntimeError(f"could not read the version of {blender}: {out[-2000:]}")


class RenderFailed(Exception):
    """A render subprocess that did not produce an image."""

    def __init__(self, run):
        self.run = run
        super().__init__(f"{run.describe()}\n{run.output[-4000:]}")


@dataclass
class Run:
    """One finished render subprocess."""
    cmd: list
    returncode: int
    stdout: str
    stderr: str
    wall: float            # seconds, the whole process
    max_rss_kb: int        # peak resident memory of that process
    cpu: float             # user + system CPU seconds of that process
    out: str

    @property
    def output(self):
        return self.stdout + self.stderr

    @property
    def crashed(self):
        return self.returncode < 0  # killed by a signal (SIGSEGV, SIGABRT, ...)

    @property
    def message(self):
        """The error printed by render_scene.py, or ''."""
        lines = [ln for ln in self.stderr.splitlines() if ln.startswith("RENDER FAILED:")]
        return lines[-1][len("RENDER FAILED:"):].strip() if lines else ""

    def describe(self):
        what = (f"crashed (signal {-self.returncode})" if self.crashed
                else f"exited with {self.returncode}")
        return f"{' '.join(self.cmd)}: {what} after {self.wall:.1f} s; {self.message}"


def run_render(blender, scene, engine, res=RES, bounces=0, samples=64, settings=None,
               seed=0, regions=False, out=None, timeout=1800, memory_limit_gb=None):
    """Run one render subprocess and return its Run (whatever its outcome)."""
    if blender not in BLENDERS:
        raise RuntimeError(f"Blender {blender!r} is not installed here (have {list(BLENDERS)})")
    if out is None:
        fd, out = tempfile.mkstemp(suffix=".npz", prefix=f"{scene}_{engine}_")
        os.close(fd)
    args = ["--scene", scene, "--engine", engine, "--res", str(res), "--out", out,
            "--bounces", str(bounces), "--samples", str(samples), "--seed", str(seed)]
    if regions:
        args.append("--regions")
    for key, value in (settings or {}).items():
        if isinstance(value, bool):
            value = "true" if value else "false"
        args += ["--set", f"{key}={value}"]
    other = scene_file(scene)
    cmd = script_command(blender, other[0], *args) if other else BLENDERS[blender] + args

    def limit():
        if memory_limit_gb:
            n = int(memory_limit_gb * 2**30)
            resource.setrlimit(resource.RLIMIT_AS, (n, n))

    t0 = time.perf_counter()
    with tempfile.TemporaryFile("w+") as so, tempfile.TemporaryFile("w+") as se:
        proc = subprocess.Popen(cmd, stdout=so, stderr=se, cwd=REPO, preexec_fn=limit)
        deadline = t0 + timeout
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() > deadline:
                proc.kill()
                pid, status, usage = os.wait4(proc.pid, 0)
                break
            time.sleep(0.02)
        proc.returncode = os.waitstatus_to_exitcode(status)
        so.seek(0)
        se.seek(0)
        stdout, stderr = so.read(), se.read()
    wall = time.perf_counter() - t0
    if wall > timeout:
        stderr += f"\nRENDER FAILED: timed out after {timeout} s"
    return Run(cmd, proc.returncode, stdout, stderr, wall, usage.ru_maxrss,
               usage.ru_utime + usage.ru_stime, out)


@dataclass
class Result:
    image: np.ndarray      # float32 (H, W, 4), rows bottom to top, linear
    seconds: float         # the time of bpy.ops.render.render
    version: str
    info: dict
    regions: dict = field(default_factory=dict)  # name -> bool (H, W)
    wall: float = 0.0      # the whole subprocess, or 0 from the cache
    cpu: float = 0.0       # its CPU seconds (user + system), or 0 from the cache

    def rgb(self):
        return self.image[..., :3].astype(np.float64)


def _load(path, wall=0.0, cpu=0.0):
    with np.load(path, allow_pickle=False) as d:
        names = [str(n) for n in d["region_names"]]
        return Result(image=d["image"], seconds=float(d["seconds"]),
                      version=str(d["version"]), info=json.loads(str(d["info"])),
                      regions={n: d["regions"][i] for i, n in enumerate(names)}, wall=wall,
                      cpu=cpu)


def _file_hash(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()[:16]


def cache_key(blender, scene, res, bounces, samples, seed):
    parts = dict(scene=scene, res=res, bounces=bounces, samples=samples, seed=seed,
                 blender=blender_version(blender), scenes=_file_hash(SCENES),
                 script=_file_hash(SCRIPT))
    other = scene_file(scene)
    if other:  # its builder and script too (scenes.py's stay unkeyed)
        parts.update({name: _file_hash(path) for name, path in other[1].items()})
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:24]


_SESSION = {}  # cache key -> Result, for this Python process


def render_result(blender, scene, engine, res=RES, bounces=0, samples=None, settings=None,
                  seed=0, regions=False):
    """Render and return a Result; raise RenderFailed if no image came out.

    CYCLES renders are references: cached in memory and in tests/.cache, always with their
    region masks. samples=None takes CYCLES_SAMPLES for the scene. RSM renders one bounce
    unless settings ask for more (the add-on's default is 4): most comparisons are with
    Cycles at one bounce.
    """
    if engine == "RSM":
        settings = dict({"bounces": 1}, **(settings or {}))
    if samples is None:
        samples = CYCLES_SAMPLES.get((scene, bounces), 64)
    if engine == "CYCLES":
        key = cache_key(blender, scene, res, bounces, samples, seed)
        if key in _SESSION:
            return _SESSION[key]
        name = f"{scene}-b{bounces}-s{samples}-{blender}-{key}.npz"
        os.makedirs(os.path.dirname(USED_LIST), exist_ok=True)
        with open(USED_LIST, "a") as used:
            used.write(name + "\n")
        path = os.path.join(CACHE_DIR, name)
        stored = os.path.join(REFERENCE_DIR, name)
        if os.path.exists(stored):
            result = _load(stored)
        elif not os.path.exists(path):
            os.makedirs(CACHE_DIR, exist_ok=True)
            tmp = path + f".{os.getpid()}.tmp.npz"
            run = run_render(blender, scene, engine, res, bounces, samples, None, seed,
                             regions=True, out=tmp)
            if run.returncode != 0 or not os.path.exists(tmp):
                raise RenderFailed(run)
            os.replace(tmp, path)
            result = _load(path, run.wall, run.cpu)
        else:
            result = _load(path)
        _SESSION[key] = result
        return result
    run = run_render(blender, scene, engine, res, bounces, samples, settings, seed, regions)
    try:
        if run.returncode != 0 or not os.path.exists(run.out) or os.path.getsize(run.out) == 0:
            raise RenderFailed(run)
        return _load(run.out, run.wall, run.cpu)
    finally:
        if os.path.exists(run.out):
            os.remove(run.out)


def render(blender, scene, engine, res=RES, bounces=0, samples=None, settings=None):
    """(image, seconds): image float32 (H, W, 4), rows bottom to top, linear."""
    r = render_result(blender, scene, engine, res, bounces, samples, settings)
    return r.image, r.seconds


# ----------------------------------------------------------------------------- metrics

# One implementation of the figures for the tests, the benchmarks and the comparison command
# (addon/rsm_render/metrics.py).
rel_rmse = metrics.rel_rmse
mean_ratio = metrics.mean_ratio


def region_mean(img, mask):
    """Mean RGB (3,) over the pixels of a bool (H, W) mask."""
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        raise ValueError("empty region mask")
    return np.asarray(img, dtype=np.float64)[..., :3][mask].mean(axis=0)


def bleed(img, regions, surface):
    """Colour bleeding on a white surface of the Cornell box: (R/G by the red wall) / (R/G by
    the green wall), over the reference's region masks; 1 without indirect light."""
    def red_over_green(mask):
        m = region_mean(img, mask)
        return float(m[0] / m[1])
    return (red_over_green(regions[f"{surface}_by_red"])
            / red_over_green(regions[f"{surface}_by_green"]))


def bleed_log_ratio(image, ref, surface):
    """log(bleed of image) / log(bleed of the reference Result ref): 1 when the two bleed
    alike, 0 when the image shows none."""
    return math.log(bleed(image, ref.regions, surface)) / math.log(
        bleed(ref.image, ref.regions, surface))


def noise_estimate(a, b):
    """The noise of one render, from two renders that differ only in their seed."""
    return rel_rmse(a, b) / math.sqrt(2.0)


def record(name, **figures):
    """Print the figures of a test and append them to tests/out/figures.txt."""
    def fmt(v):
        return f"{v:.5g}" if isinstance(v, float) else str(v)
    line = f"{time.strftime('%Y-%m-%d %H:%M:%S')} {name}: " + ", ".join(
        f"{k}={fmt(v)}" for k, v in figures.items())
    print(line)
    os.makedirs(OUT_DIR, exist_ok=True)
    with open(FIGURES, "a") as f:
        f.write(line + "\n")


# ----------------------------------------------------------------------------- measurements

def measure_noise(blenders, cases, seeds=(0, 1)):
    """Each Cycles reference at two seeds (through the cache: seed 0 is the tests' reference,
    seed 1 the one tools/figures.py spread renders); print noise and time (wall and CPU are 0
    for a cached render), and write the noise into tests/figures.json as reference_noise of
    the cases that use the reference."""
    import figure_table  # noqa: PLC0415
    for blender in blenders:
        for (scene, bounces), samples in cases:
            results = [render_result(blender, scene, "CYCLES", res_for(blender, scene), bounces,
                                     samples, seed=seed)
                       for seed in seeds]
            n = noise_estimate(results[0].image, results[1].image)
            if samples == CYCLES_SAMPLES.get((scene, bounces)):
                table = figure_table.load()
                for case in table["cases"].values():
                    if (case.get("scene"), case.get("cycles_bounces")) == (scene, bounces) \
                            and "reference_noise" in case:
                        case["reference_noise"][BLENDER_IDS[blender]] = float(f"{n:.4g}")
                figure_table.save(table)
            record("cycles-noise", blender=blender, version=results[0].version, scene=scene,
                   bounces=bounces, samples=samples, noise_rel_rmse=n,
                   render_s=results[0].seconds, wall_s=results[0].wall,
                   cpu_s=results[0].cpu, load=os.getloadavg()[0])


def measure_lights(blenders, samples=64):
    """Cycles' light units, read at the foot of a light 2 m above a white (0.8) plane."""
    albedo, height, power = 0.8, 2.0, 1000.0
    for blender in blenders:
        foot = {}
        for scene in ("probe_point", "probe_spot_axis", "probe_spot_tilted", "probe_area",
                      "probe_sun", "plane_point"):
            r = render_result(blender, scene, "CYCLES", RES, 0, samples)
            foot[scene] = float(region_mean(r.image, r.regions["foot"]).mean())
        tilt = math.radians(40.0)
        point = foot["probe_point"]
        record("cycles-lights", blender=blender, version=blender_version(blender),
               point_pixel=point,
               point_expected=albedo / math.pi * power / (4 * math.pi * height ** 2),
               spot_axis_over_point=foot["probe_spot_axis"] / point,
               spot_40deg_over_point=foot["probe_spot_tilted"] / point,
               cos40=math.cos(tilt),
               area_irradiance=foot["probe_area"] * math.pi / albedo,
               area_expected_P_over_4d2=power / (4 * height ** 2),
               sun3_pixel=foot["probe_sun"], sun3_expected=albedo / math.pi * 3.0)


def store_references():
    """Copy the references of USED_LIST (the last whole run's) into REFERENCE_DIR from the
    cache, and remove those there that it did not use."""
    with open(USED_LIST) as f:
        used = sorted({line.strip() for line in f if line.strip()})
    os.makedirs(REFERENCE_DIR, exist_ok=True)
    for name in used:
        target = os.path.join(REFERENCE_DIR, name)
        if not os.path.exists(target):
            shutil.copyfile(os.path.join(CACHE_DIR, name), target)
    dropped = [n for n in os.listdir(REFERENCE_DIR) if n not in set(used)]
    for name in dropped:
        os.remove(os.path.join(REFERENCE_DIR, name))
    size = sum(os.path.getsize(os.path.join(REFERENCE_DIR, n)) for n in used)
    print(f"{len(used)} references in {REFERENCE_DIR} ({size / 2**20:.1f} MiB), "
          f"{len(dropped)} dropped")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("what", choices=("noise", "lights", "store"))
    p.add_argument("--blender", action="append", choices=sorted(BLENDERS))
    p.add_argument("--scene", action="append", help="noise: only these scenes")
    p.add_argument("--samples", type=int, help="noise: this many samples instead")
    a = p.parse_args(argv)
    blenders = a.blender or sorted(BLENDERS)
    if a.what == "store":
        store_references()
    elif a.what == "noise":
        cases = [((s, b), a.samples or n) for (s, b), n in CYCLES_SAMPLES.items()
                 if not a.scene or s in a.scene]
        measure_noise(blenders, cases)
    else:
        measure_lights(blenders)


if __name__ == "__main__":
    main()
