"""This tree's render time against another commit's, side by side in one run.

    .venv/bin/python bench/versus_commit.py a0b64ca            # Cornell box and sun room
    .venv/bin/python bench/versus_commit.py a0b64ca --rounds 5 --renders 5 --scene sun_room
    .venv/bin/python bench/versus_commit.py a0b64ca --set bounces=1   # this tree at one bounce

Builds the commit's core and add-on in a temporary git worktree (removed afterwards), then
renders each test scene (tests/blender/scenes.py of this tree, so both render the same scene)
at 256 x 256 with each add-on's default settings (this tree's changed by --set) in Blender 4.5 (the pip bpy), from export to
pixels as bpy.ops.render.render takes it. Each round starts one Blender process per tree and
scene, which renders once to warm up and then --renders times; the trees take turns, so a
neighbour's load on a shared machine falls on both. Prints, per scene and tree, the median and
the least wall time, the median CPU time of the process over the render (user + system, all
threads: the work done, which another job's load changes less than the wall time), and each
one's ratio to the other commit's.
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
PYTHON = os.path.join(REPO, ".venv", "bin", "python")

# Runs in a Blender (the bpy module): argv = add-on folder, scenes folder, scene, renders, and
# the scene.rsm settings to change from the add-on's defaults (JSON). Prints the wall and CPU
# time of each render after the first, and the last render's bounce count and its reason.
INNER = r'''
import json, os, resource, sys, time
addon, scenes_dir, name, renders = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
settings = json.loads(sys.argv[5])
import bpy
sys.path[:0] = [scenes_dir, addon]
import dense_scenes, scenes, sky_scenes, world_scenes
bpy.ops.wm.read_factory_settings(use_empty=False)
builders = {**scenes.BUILDERS, **world_scenes.BUILDERS, **sky_scenes.BUILDERS,
            "hall": dense_scenes.build_hall}
builders[name](256)
import rsm_render
rsm_render.register()
scene = bpy.context.scene
scene.render.engine = "RSM"
scene.render.use_compositing = False
for key, value in settings.items():
    setattr(scene.rsm, key, value)
out = []
for i in range(renders + 1):
    r0, t0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    bpy.ops.render.render(write_still=False)
    t1, r1 = time.perf_counter(), resource.getrusage(resource.RUSAGE_SELF)
    if i:
        out.append((t1 - t0, r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime))
print("TIMES " + json.dumps(out), flush=True)
stats = getattr(sys.modules.get("rsm_render.engine"), "last_timing", {}).get("stats", {})
print("BOUNCES " + json.dumps([stats.get("bounces"), stats.get("bounce_reason")]), flush=True)
os._exit(0)
'''


def build(commit, where):
    subprocess.run(["git", "-C", REPO, "worktree", "add", "-q", "--detach", where, commit],
                   check=True)
    subprocess.run(["cmake", "-S", where, "-B", os.path.join(where, "build"),
                    "-DCMAKE_BUILD_TYPE=Release", "-DPython3_EXECUTABLE=/usr/bin/python3"],
                   check=True, stdout=subprocess.DEVNULL)
    subprocess.run(["cmake", "--build", os.path.join(where, "build"), "-j2", "--target", "_core"],
                   check=True, stdout=subprocess.DEVNULL)


def renders_of(addon, scene, renders, settings=None):
    """(wall, CPU) seconds of each timed render, and the last one's (bounces, reason)."""
    proc = subprocess.run([PYTHON, "-c", INNER, addon, os.path.join(REPO, "tests", "blender"),
                           scene, str(renders), json.dumps(settings or {})],
                          capture_output=True, text=True)
    found = {}
    for ln in proc.stdout.splitlines():
        key, _, rest = ln.partition(" ")
        if key in ("TIMES", "BOUNCES"):
            found[key] = json.loads(rest)
    if proc.returncode != 0 or "TIMES" not in found:
        raise RuntimeError(f"render of {scene} with {addon} failed:\n{proc.stderr[-3000:]}")
    return found["TIMES"], found.get("BOUNCES")


def add_run_arguments(p):
    """The options both benchmarks take: which scenes, how many rounds and renders."""
    p.add_argument("--scene", action="append", help="of tests/blender/scenes.py, world_scenes.py "
                   "(world_hdri, sky_room), sky_scenes.py (sky_suzanne) or dense_scenes.py (hall) "
                   "(default: cornell_spot and sun_room)")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--renders", type=int, default=5, help="timed renders per process")


def take_turns(runs, scenes, rounds, renders):
    """Renders each scene with each run {name: (add-on folder, settings)} in turns, `rounds`
    times; returns {(name, scene): [(wall, CPU), ...]} and {(name, scene): (bounces, reason)}
    of the last render."""
    got = {(k, s): [] for k in runs for s in scenes}
    ran = {}
    for r in range(rounds):
        for s in scenes:
            for k, (addon, settings) in runs.items():
                times, ran[(k, s)] = renders_of(addon, s, renders, settings)
                got[(k, s)] += times
        print(f"round {r + 1} of {rounds} done", flush=True)
    return got, ran


def summary(times):
    """(median wall, least wall, median CPU) of (wall, CPU) pairs."""
    return (statistics.median(w for w, _ in times), min(w for w, _ in times),
            statistics.median(c for _, c in times))


def row(scene, name, m, base):
    """One printed line: a summary and its ratios to the base's."""
    return (f"{scene:14s} {name:12s} {m[0]:11.3f}s {m[1]:10.3f}s {m[2]:10.3f}s   "
            + ", ".join(f"{x / y:.2f}x" for x, y in zip(m, base)))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("commit", help="the commit to compare with (e.g. the one before a change)")
    add_run_arguments(p)
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a scene.rsm setting of this tree's renders (a number), e.g. bounces=1")
    args = p.parse_args(argv)
    this_settings = {}
    for item in args.set:
        name, _, value = item.partition("=")
        this_settings[name] = float(value) if "." in value else int(value)
    scenes = args.scene or ["cornell_spot", "sun_room"]
    tmp = tempfile.mkdtemp(prefix="rsm-versus-")
    other = os.path.join(tmp, "tree")
    try:
        build(args.commit, other)
        trees = {args.commit: (os.path.join(other, "addon"), {}),
                 "this tree": (os.path.join(REPO, "addon"), this_settings)}
        got, _ = take_turns(trees, scenes, args.rounds, args.renders)
    finally:
        subprocess.run(["git", "-C", REPO, "worktree", "remove", "--force", other],
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"\n256 x 256, default settings{' but ' + ', '.join(args.set) + ' in this tree' if args.set else ''}, "
          f"Blender 4.5: {args.rounds} rounds x {args.renders} renders per tree and scene")
    print(f"{'scene':14s} {'tree':12s} {'wall median':>12s} {'wall least':>11s} "
          f"{'CPU median':>11s}   ratios to {args.commit} (wall median, least, CPU)")
    for s in scenes:
        base = summary(got[(args.commit, s)])
        for t in trees:
            print(row(s, t, summary(got[(t, s)]), base))
    return 0


if __name__ == "__main__":
    sys.exit(main())
