"""Frame-range renders in Blender subprocesses, as a farm runs them: the add-on installed from
its zip into a fresh user scripts folder, the animated scene saved as a .blend, then one
Blender process per chunk of frames. Used by test_animation.py and test_farm.py.

Blender 3.4 renders with its command line (``blender -b --addons rsm_render FILE -s S -e E
-a``); the bpy module (4.5) has none and renders through farm/render_chunk.py, which does the
same through bpy.ops.render.render(animation=True).
"""

import glob
import json
import os
import subprocess
import sys
import textwrap
import zipfile
from dataclasses import dataclass

import numpy as np
import pytest

import blender_harness as bh

REPO = bh.REPO
ANIM_SCENES = os.path.join(bh.TESTS, "blender", "anim_scenes.py")
RENDER_CHUNK = os.path.join(REPO, "farm", "render_chunk.py")
BUILD_ZIP = os.path.join(REPO, "tools", "build_zip.py")


@dataclass
class Farm:
    """One Blender with the add-on installed from the zip and the animated scene saved."""
    blender: str       # 'bpy' or 'blender3'
    root: str          # a temporary folder holding all of it
    zip_path: str
    scripts: str       # BLENDER_USER_SCRIPTS, with addons/rsm_render from the zip
    blend: str

    @property
    def env(self):
        env = dict(os.environ, BLENDER_USER_SCRIPTS=self.scripts,
                   BLENDER_USER_CONFIG=os.path.join(self.root, "config"),
                   BLENDER_USER_RESOURCES=os.path.join(self.root, "resources"),
                   TMPDIR=os.path.join(self.root, "tmp"))
        env.pop("PYTHONPATH", None)
        return env

    def chunk_argv(self, start, end, output, probe=None):
        """The command that renders frames start..end to ``output`` ('#' for digits)."""
        if self.blender == "bpy":
            argv = [sys.executable, RENDER_CHUNK, self.blend, str(start), str(end),
                    "--output", output]
            if probe:  # the same, with the memory probe installed first
                code = textwrap.dedent(f"""
                    import os, sys
                    sys.path[:0] = [{os.path.dirname(RENDER_CHUNK)!r}, {os.path.dirname(ANIM_SCENES)!r}]
                    import anim_scenes, render_chunk
                    render_chunk.render_range({self.blend!r}, {start}, {end}, {output!r},
                                              before_render=lambda s: anim_scenes.install_probe({probe!r}))
                    sys.stdout.flush(); os._exit(0)
                """)
                argv = [sys.executable, "-c", code]
            return argv
        argv = [bh.BLENDERS["blender3"][0], "-b", "--addons", "rsm_render", self.blend,
                "-o", output, "-s", str(start), "-e", str(end)]
        if probe:
            argv += ["--python", ANIM_SCENES]
        argv.append("-a")
        if probe:
            argv += ["--", "--probe", probe]
        return argv

    def run(self, argv, timeout=600):
        run = subprocess.run(argv, capture_output=True, text=True, env=self.env,
                             timeout=timeout, cwd=self.root)
        assert run.returncode == 0, (f"{argv[:8]}... exited with {run.returncode}\n"
                                     f"{(run.stdout + run.stderr)[-4000:]}")
        return run


def farms_fixture(frames, res=64):
    """A module-scoped pytest fixture: farms(blender) -> the Farm of that Blender (make_farm
    with `frames` frames at `res` pixels), made once per Blender for the module."""
    @pytest.fixture(scope="module")
    def farms(tmp_path_factory):
        cache = {}

        def get(blender):
            if blender not in cache:
                cache[blender] = make_farm(blender, str(tmp_path_factory.mktemp(blender)),
                                           res=res, frames=frames)
            return cache[blender]
        return get
    return farms


def make_farm(blender, root, res=64, frames=50):
    """Build the zip, install it into root/scripts/addons, save root/anim.blend."""
    os.makedirs(os.path.join(root, "tmp"), exist_ok=True)
    zip_path = os.path.join(root, "rsm_render.zip")
    subprocess.run([sys.executable, BUILD_ZIP, "--no-build", "--output", zip_path],
                   check=True, capture_output=True, timeout=120)
    scripts = os.path.join(root, "scripts")
    with zipfile.ZipFile(zip_path) as z:
        z.extractall(os.path.join(scripts, "addons"))
    blend = os.path.join(root, "anim.blend")
    farm = Farm(blender, root, zip_path, scripts, blend)
    args = ["--", "--save", blend, "--res", str(res), "--frames", str(frames)]
    if blender == "bpy":
        argv = [sys.executable, ANIM_SCENES] + args
    else:
        argv = [bh.BLENDERS["blender3"][0], "-b", "--factory-startup", "--python",
                ANIM_SCENES] + args
    farm.run(argv)
    return farm


READ_EXR = textwrap.dedent("""
    import json, os, sys
    import bpy
    import numpy as np
    paths = json.loads(sys.argv[1]); out = sys.argv[2]
    arrays = {}
    for i, path in enumerate(paths):
        image = bpy.data.images.load(path, check_existing=False)
        w, h = image.size
        pixels = np.empty(w * h * 4, dtype=np.float32)
        image.pixels.foreach_get(pixels)
        arrays[f"i{i}"] = pixels.reshape(h, w, 4)
        bpy.data.images.remove(image)
    np.savez(out, **arrays)
    sys.stdout.flush(); os._exit(0)
""")


def read_exrs(paths, scratch):
    """{path: float32 (H, W, 4)} of EXR files, decoded by Blender 4.5's bpy in one process."""
    out = os.path.join(scratch, "decoded.npz")
    subprocess.run([sys.executable, "-c", READ_EXR, json.dumps(list(paths)), out], check=True,
                   capture_output=True, timeout=300)
    with np.load(out) as d:
        return {path: d[f"i{i}"] for i, path in enumerate(paths)}


def frames_in(folder, prefix="frame_"):
    """{frame number: path} of the EXR files in a folder."""
    found = {}
    for path in glob.glob(os.path.join(folder, prefix + "*.exr")):
        found[int(os.path.basename(path)[len(prefix):-len(".exr")])] = path
    return found
