"""Render farms: a frame range rendered in parallel chunks by separate Blender processes gives
the same pixels as one process, and the Flamenco job type (farm/flamenco/rsm_render.js)
compiles into exactly such chunk commands, which are run here as they are.

There is no Flamenco Manager here: the job type's compileJob() runs under Node with a mock
of the Manager's API (farm/flamenco/compile_job.js), which also puts each command line
together the way a Worker does. In Blender 3.4 the commands it produces are run verbatim;
the bpy module has no command line, so there the chunks run through farm/render_chunk.py.
"""

import json
import os
import re
import shutil
import subprocess
import zipfile

import numpy as np
import pytest

import blender_harness as bh
import farm_harness as fh

REPO = bh.REPO
JOB_TYPE = os.path.join(REPO, "farm", "flamenco", "rsm_render.js")
COMPILE = os.path.join(REPO, "farm", "flamenco", "compile_job.js")
NODE = shutil.which("node")
FRAMES = 6  # two chunks of three: enough for a chunk to start mid-animation


def _settings(**overrides):
    settings = {"frames": "1-7", "chunk_size": 3, "addon_zip": "{jobs}/rsm_render.zip",
                "render_output_root": "/render", "add_path_components": 0,
                "render_output_path": "/render/shot/{timestamp}/######",
                "blendfile": "/shared/shot.blend", "format": "OPEN_EXR", "engine": "RSM"}
    settings.update(overrides)
    return settings


def compile_job(tmp_path, settings, variables=None):
    """Run compileJob() under Node; returns its JSON output (or raises with Node's error)."""
    if NODE is None:
        pytest.fail("node is needed for the Flamenco job type tests (apt-get install nodejs)")
    job = {"settings": settings, "created": "2026-12-14T10:20:30Z",
           "variables": variables or {"blender": "/opt/blender/blender",
                                      "blenderArgs": "-b -y", "jobs": "/shared/jobs"}}
    path = tmp_path / "job.json"
    path.write_text(json.dumps(job))
    run = subprocess.run([NODE, COMPILE, JOB_TYPE, str(path)], capture_output=True,
                         text=True, timeout=60)
    if run.returncode == 3:
        raise RuntimeError(re.search(r"COMPILE ERROR: (.*)", run.stderr).group(1))
    assert run.returncode == 0, f"node exited with {run.returncode}:\n{run.stderr[-3000:]}"
    return json.loads(run.stdout)


def _argv(task):
    (command,) = task["commands"]
    assert command["name"] == "blender-render"
    return command["argv"]


# ----------------------------------------------------------------------------- job type

def test_job_type_parses():
    if NODE is None:
        pytest.fail("node is needed (apt-get install nodejs)")
    for script in (JOB_TYPE, COMPILE):
        run = subprocess.run([NODE, "--check", script], capture_output=True, text=True)
        assert run.returncode == 0, run.stderr


def test_job_type_settings(tmp_path):
    job_type = compile_job(tmp_path, _settings())["job_type"]
    keys = {s["key"]: s for s in job_type["settings"]}
    assert job_type["label"] == "RSM Render"
    for key in ("frames", "chunk_size", "addon_zip", "render_output_path", "blendfile",
                "format", "engine"):
        assert key in keys, f"no {key} setting"
    assert keys["addon_zip"]["required"] and keys["frames"]["required"]
    assert keys["engine"]["eval"] == "C.scene.render.engine"


def test_job_compiles_into_chunk_commands(tmp_path):
    out = compile_job(tmp_path, _settings())
    tasks = out["tasks"]
    assert [t["name"] for t in tasks] == ["render-1-3", "render-4-6", "render-7"]
    assert all(t["type"] == "blender" and not t["dependencies"] for t in tasks)
    output = "/render/shot/20261214-102030/######"
    assert out["settings"]["render_output_path"] == output
    for task, (start, end) in zip(tasks, [(1, 3), (4, 6), (7, 7)]):
        argv = _argv(task)
        # {blender} {blenderArgs} setup FILE args: the order of Flamenco's blender-render.
        assert argv[:7] == ["/opt/blender/blender", "-b", "-y", "--factory-startup",
                            "--python-exit-code", "2", "--python-expr"]
        setup = argv[7]
        assert '_rsm_setup("/shared/jobs/rsm_render.zip")' in setup
        compile(setup, "setup", "exec")  # valid Python
        assert argv[8:] == ["/shared/shot.blend", "-E", "RSM", "--render-output", output,
                            "--render-format", "OPEN_EXR", "-s", str(start), "-e", str(end),
                            "-a"]


def test_job_with_gaps_uses_frame_lists(tmp_path):
    tasks = compile_job(tmp_path, _settings(frames="1-2, 5, 9-12", chunk_size=4))["tasks"]
    assert [t["name"] for t in tasks] == ["render-1-2,5,9", "render-10-12"]
    assert _argv(tasks[0])[-2:] == ["-f", "1..2,5,9"]
    assert _argv(tasks[1])[-5:] == ["-s", "10", "-e", "12", "-a"]


@pytest.mark.parametrize("overrides, message", [
    ({"engine": "CYCLES"}, r"renders with \"CYCLES\".*RSM"),
    ({"format": "FFMPEG"}, r"only renders images"),
    ({"addon_zip": ""}, r"addon_zip"),
])
def test_job_refuses(tmp_path, overrides, message):
    with pytest.raises(RuntimeError, match=message):
        compile_job(tmp_path, _settings(**overrides))


# ----------------------------------------------------------------------------- in Blender

farms = fh.farms_fixture(FRAMES)


def _chunk_argvs(farm, tmp_path, output):
    """The two chunk commands: from the Flamenco job type (Blender 3.4) or render_chunk.py."""
    if farm.blender == "bpy":
        pattern = os.path.join(output, "######")
        return [farm.chunk_argv(1, 3, pattern), farm.chunk_argv(4, 6, pattern)]
    tasks = compile_job(tmp_path, _settings(
        frames=f"1-{FRAMES}", chunk_size=3, addon_zip=farm.zip_path, blendfile=farm.blend,
        render_output_path=os.path.join(output, "######")),
        variables={"blender": bh.BLENDERS["blender3"][0], "blenderArgs": "-b -y"})["tasks"]
    assert [t["name"] for t in tasks] == ["render-1-3", "render-4-6"]
    return [_argv(t) for t in tasks]


def _run_parallel(farm, argvs):
    procs = [subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              env=farm.env, cwd=farm.root) for argv in argvs]
    results = []
    for proc in procs:
        out, _ = proc.communicate(timeout=600)
        results.append((proc.returncode, out))
    return results


@pytest.mark.blender
def test_parallel_chunks_match_one_process(blender, farms, tmp_path):
    farm = farms(blender)
    whole_dir = os.path.join(farm.root, "whole")
    farm.run(farm.chunk_argv(1, FRAMES, os.path.join(whole_dir, "frame_####")))
    chunk_dir = os.path.join(farm.root, "chunks")
    for code, out in _run_parallel(farm, _chunk_argvs(farm, tmp_path, chunk_dir)):
        assert code == 0, out[-4000:]
        if blender == "blender3":  # the job type's setup registered the zip's add-on
            assert re.search(r"RSM Render add-on from .*rsm_render-[0-9a-f]{16}", out), out[-2000:]
        # The engine's stats line: without the add-on Blender renders with another engine.
        assert "Lights: 1 direct" in out, f"the chunk did not render with RSM:\n{out[-2000:]}"
    whole = fh.frames_in(whole_dir)
    chunks = fh.frames_in(chunk_dir, prefix="")
    assert sorted(whole) == sorted(chunks) == list(range(1, FRAMES + 1))
    images = fh.read_exrs([whole[f] for f in whole] + [chunks[f] for f in chunks],
                          str(tmp_path))
    differing = [f for f in whole if not np.array_equal(images[whole[f]], images[chunks[f]])]
    bh.record(f"farm_chunks[{blender}]", frames=FRAMES, chunks=2, differing_frames=len(differing))
    assert images[whole[1]][..., :3].mean() > 0.01
    assert not differing, f"frames {differing} differ between the chunks and one process"


@pytest.mark.blender
def test_setup_fails_the_task_when_the_addon_cannot_register(farms, tmp_path):
    """A zip whose core is for another Python: the task exits with status 2 before any frame,
    rather than Blender rendering the frames with another engine."""
    if "blender3" not in bh.BLENDERS:
        pytest.fail("Blender 3.4 (the program) is needed: apt-get install blender")
    farm = farms("blender3")
    bad = os.path.join(str(tmp_path), "bad.zip")
    with zipfile.ZipFile(farm.zip_path) as src, zipfile.ZipFile(bad, "w") as dst:
        for item in src.infolist():
            dst.writestr(re.sub(r"_core\.cpython-\d+-", "_core.cpython-310-", item.filename),
                         src.read(item))
    output = os.path.join(str(tmp_path), "out")
    tasks = compile_job(tmp_path, _settings(
        frames="1-1", addon_zip=bad, blendfile=farm.blend,
        render_output_path=os.path.join(output, "######")),
        variables={"blender": bh.BLENDERS["blender3"][0], "blenderArgs": "-b -y"})["tasks"]
    ((code, out),) = _run_parallel(farm, [_argv(tasks[0])])
    assert code == 2, f"exit {code}\n{out[-3000:]}"
    assert "built for another Python" in out
    assert not os.path.exists(output) or not os.listdir(output), "a frame was written"


@pytest.mark.blender
def test_render_chunk_fails_without_the_addon(farms, tmp_path):
    """farm/render_chunk.py (the bpy module's chunk command) exits with 1 and writes no frame
    when the add-on is not installed, rather than rendering with another engine."""
    farm = farms("bpy")
    env = dict(farm.env, BLENDER_USER_SCRIPTS=str(tmp_path / "no_scripts"))
    output = tmp_path / "out"
    run = subprocess.run(farm.chunk_argv(1, 1, str(output / "frame_####")), env=env,
                         capture_output=True, text=True, timeout=300, cwd=farm.root)
    assert run.returncode == 1, (run.stdout + run.stderr)[-3000:]
    assert "did not enable" in run.stderr and "rsm_render" in run.stderr
    assert not output.exists() or not list(output.iterdir()), "a frame was written"
