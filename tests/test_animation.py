"""Animation: a frame range renders in one Blender process with memory that stays flat, and
every frame is the same picture whichever process renders it.

The scene (tests/blender/anim_scenes.py) is the Cornell room at 64 x 64 with the camera on a
Track To constraint sliding along the front wall and a point light moving under the ceiling,
keyframed over 50 frames, saved as a .blend; the add-on is installed from its zip into a
fresh user scripts folder (tests/farm_harness.py).

Memory is measured after every frame (a render_post handler) as glibc's bytes in use
(glibc's mallinfo2, heap in use + mmap'ed blocks, under the bpy module; jemalloc's
stats.allocated in Debian's Blender 3.4, which links jemalloc) and as the process's resident size. The bytes in
use are the sound measure of a leak: everything the C core allocates comes from malloc and
must be freed when a frame ends, so a core (or export) that keeps anything per frame adds it
there, while the resident size also moves with pages the allocator keeps or returns.
"""

import json
import os

import numpy as np
import pytest

import blender_harness as bh
import farm_harness as fh

pytestmark = pytest.mark.blender

FRAMES = 50
MIB = 2.0 ** 20

# Allowed growth of the bytes in use from frame 10 to frame 50 (frames 1-9 warm up caches:
# Python imports, Blender's render pipeline, the allocator's arenas of the core's threads).
# The test records what it measures ('anim_memory' in tests/out/figures.txt): tens of KiB in
# both Blenders, while a leak of 256 KiB a frame added on purpose (a render_pre handler calling
# malloc) grew it by some 10 MiB, so a leak of a quarter of this scene's smallest map fails.
HEAP_GROWTH_LIMIT = 1.0 * MIB


farms = fh.farms_fixture(FRAMES)


@pytest.fixture(scope="module")
def long_run(farms):
    """All 50 frames in one process, with the memory probe: (farm, {frame: path}, samples)."""
    cache = {}

    def get(blender):
        if blender not in cache:
            farm = farms(blender)
            out = os.path.join(farm.root, "long")
            probe = os.path.join(farm.root, "memory.json")
            run = farm.run(farm.chunk_argv(1, FRAMES, os.path.join(out, "frame_####"), probe))
            with open(probe) as f:
                samples = json.load(f)
            cache[blender] = (farm, fh.frames_in(out), samples, run)
        return cache[blender]
    return get


def test_memory_is_flat_over_50_frames(blender, long_run):
    farm, frames, samples, run = long_run(blender)
    assert sorted(frames) == list(range(1, FRAMES + 1)), f"frames written: {sorted(frames)}"
    assert [s["frame"] for s in samples] == list(range(1, FRAMES + 1))
    heap = np.array([s["heap"] for s in samples], dtype=np.float64)
    rss = np.array([s["rss"] for s in samples], dtype=np.float64)
    allocator = samples[0]["allocator"]
    assert (heap > 0).all(), f"no allocator statistics ({allocator})"
    warm = slice(9, None)  # frames 10..50
    slope = np.polyfit(np.arange(FRAMES)[warm], heap[warm], 1)[0]
    growth = heap[-1] - heap[9]
    bh.record(f"anim_memory[{blender}]", frames=FRAMES, allocator=allocator,
              heap_first_mib=heap[0] / MIB, heap_f10_mib=heap[9] / MIB,
              heap_last_mib=heap[-1] / MIB, heap_max_mib=heap.max() / MIB,
              heap_growth_f10_f50_kib=growth / 1024, heap_slope_kib_per_frame=slope / 1024,
              rss_first_mib=rss[0] / MIB, rss_f10_mib=rss[9] / MIB, rss_last_mib=rss[-1] / MIB,
              rss_max_mib=rss.max() / MIB)
    # A leak of one frame's scratch would be at least the 256^2 float shadow map (256 KiB)
    # per frame, 10 MiB over these 40 frames.
    assert abs(growth) < HEAP_GROWTH_LIMIT, (
        f"bytes in use grew by {growth / 1024:.0f} KiB from frame 10 to {FRAMES}")
    assert heap[warm].max() - heap[warm].min() < 2 * HEAP_GROWTH_LIMIT
    # Resident size: looser (allocator pages), but a leak of scratch shows here too.
    assert rss[-1] - rss[9] < 8 * MIB, f"resident size grew {(rss[-1] - rss[9]) / MIB:.1f} MiB"


def test_frames_are_the_same_in_another_process(blender, long_run, tmp_path):
    """Frames 24-26 rendered by a process that starts at 24 are bit for bit the frames of the
    50-frame process; and the animation moves (neighbouring frames differ)."""
    farm, frames, _, _ = long_run(blender)
    out = os.path.join(farm.root, "split")
    farm.run(farm.chunk_argv(24, 26, os.path.join(out, "frame_####")))
    split = fh.frames_in(out)
    assert sorted(split) == [24, 25, 26]
    images = fh.read_exrs([frames[f] for f in (1, 24, 25, 26, FRAMES)]
                          + [split[f] for f in (24, 25, 26)], str(tmp_path))
    first, last = images[frames[1]], images[frames[FRAMES]]
    changed = float(np.mean(np.any(first != last, axis=-1)))
    step = float(np.mean(np.any(images[frames[24]] != images[frames[25]], axis=-1)))
    bh.record(f"anim_determinism[{blender}]", pixels_changed_f1_f50=changed,
              pixels_changed_f24_f25=step, mean_f1=float(first[..., :3].mean()),
              mean_f50=float(last[..., :3].mean()))
    assert np.isfinite(first).all() and first[..., :3].mean() > 0.01
    assert changed > 0.5, "the animation did not change the picture"
    assert step > 0.05, "neighbouring frames are the same picture"
    for f in (24, 25, 26):
        a, b = images[frames[f]], images[split[f]]
        assert np.array_equal(a, b), (
            f"frame {f} differs between processes: {np.count_nonzero(a != b)} values, "
            f"max {np.abs(a - b).max()}")
