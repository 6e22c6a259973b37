"""Renders of the feature scenes (tests/blender/feature_scenes.py) and a reader for the
multilayer EXR files they write. Cycles renders are cached in tests/.cache like the other
references, keyed by the scene, the options, the Blender version and hashes of the scripts.
"""

import hashlib
import json
import os
import shutil
import struct
import tempfile

import numpy as np

import blender_harness as bh

SCRIPT = os.path.join(bh.TESTS, "blender", "render_features.py")
SCENES = os.path.join(bh.TESTS, "blender", "feature_scenes.py")


def read_exr(path):
    """{channel name: float32 (H, W) array, rows bottom to top} of an uncompressed scanline
    OpenEXR file (what render_features.py makes Blender write)."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:4] != b"\x76\x2f\x31\x01":
        raise ValueError(f"{path} is not an OpenEXR file")
    flags = struct.unpack_from("<I", data, 4)[0]
    if flags & 0x1e00:  # tiled, long names are fine; deep and multi-part are not read here
        if flags & (0x200 | 0x800 | 0x1000):
            raise ValueError(f"{path}: tiled, deep or multi-part EXR (flags {flags:#x})")
    pos, attrs = 8, {}
    while data[pos] != 0:
        end = data.index(b"\0", pos)
        name = data[pos:end].decode()
        end2 = data.index(b"\0", end + 1)
        kind = data[end + 1:end2].decode()
        size = struct.unpack_from("<i", data, end2 + 1)[0]
        attrs[name] = (kind, data[end2 + 5:end2 + 5 + size])
        pos = end2 + 5 + size
    pos += 1
    if attrs["compression"][1][0] != 0:
        raise ValueError(f"{path}: compressed EXR (method {attrs['compression'][1][0]})")
    channels, raw, p = [], attrs["channels"][1], 0
    while raw[p] != 0:
        end = raw.index(b"\0", p)
        ptype = struct.unpack_from("<i", raw, end + 1)[0]
        channels.append((raw[p:end].decode(), ptype))
        p = end + 1 + 16
    x0, y0, x1, y1 = struct.unpack("<4i", attrs["dataWindow"][1])
    width, height = x1 - x0 + 1, y1 - y0 + 1
    offsets = struct.unpack_from(f"<{height}Q", data, pos)
    dtypes = {1: np.float16, 2: np.float32, 0: np.uint32}
    planes = {name: np.empty((height, width), dtype=np.float32) for name, _ in channels}
    for offset in offsets:
        y = struct.unpack_from("<i", data, offset)[0] - y0
        q = offset + 8
        for name, ptype in channels:
            dt = np.dtype(dtypes[ptype]).newbyteorder("<")
            planes[name][y] = np.frombuffer(data, dtype=dt, count=width, offset=q)
            q += width * dt.itemsize
    return {name: plane[::-1].copy() for name, plane in planes.items()}  # bottom row first


def passes(channels, layer):
    """{pass name: (H, W, C) array} of one view layer of read_exr's channels."""
    out = {}
    for name in sorted(channels):
        parts = name.split(".")
        if len(parts) != 3 or parts[0] != layer:
            continue
        out.setdefault(parts[1], []).append((parts[2], channels[name]))
    order = "RGBAXYZ"
    return {p: np.stack([a for _, a in sorted(chs, key=lambda c: order.index(c[0][0]))], axis=-1)
            for p, chs in out.items()}


def _command(blender):
    return [blender_arg if blender_arg != bh.SCRIPT else SCRIPT
            for blender_arg in bh.BLENDERS[blender]]


def run(blender, args, out):
    """Run render_features.py with these arguments; raise bh.RenderFailed on failure."""
    cmd = _command(blender) + list(args) + ["--out", out]
    run_ = bh.Run(cmd, 0, "", "", 0.0, 0, 0.0, out)
    import subprocess
    import time
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=bh.REPO, timeout=900)
    run_.returncode, run_.stdout, run_.stderr = proc.returncode, proc.stdout, proc.stderr
    run_.wall = time.perf_counter() - t0
    if proc.returncode != 0 or not os.path.exists(out):
        raise bh.RenderFailed(run_)
    return run_


def render(blender, scene, engine, res=64, passes_on=(), samples=16, bounces=0, settings=None):
    """(passes {name: (H, W, C)}, meta dict) of one render; Cycles renders are cached. RSM
    renders one bounce unless settings ask for more, as blender_harness.render_result."""
    if engine == "RSM":
        settings = dict({"bounces": 1}, **(settings or {}))
    args = ["--scene", scene, "--engine", engine, "--res", str(res), "--samples", str(samples),
            "--bounces", str(bounces), "--passes", ",".join(passes_on)]
    for key, value in (settings or {}).items():
        args += ["--set", f"{key}={value}"]
    cache = None
    if engine == "CYCLES":
        parts = dict(args=args, blender=bh.blender_version(blender),
                     scenes=bh._file_hash(SCENES), script=bh._file_hash(SCRIPT),
                     base=bh._file_hash(bh.SCENES), base_script=bh._file_hash(bh.SCRIPT))
        key = hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:24]
        cache = os.path.join(bh.CACHE_DIR, f"feature-{scene}-{blender}-{key}.exr")
        if os.path.exists(cache) and os.path.exists(cache + ".json"):
            return _load(cache)
    tmpdir = tempfile.mkdtemp(prefix=f"{scene}_{engine}_")
    try:
        out = os.path.join(tmpdir, "render.exr")
        run(blender, args, out)
        if cache is not None:
            os.makedirs(bh.CACHE_DIR, exist_ok=True)
            shutil.copy(out + ".json", cache + f".{os.getpid()}.json")
            shutil.copy(out, cache + f".{os.getpid()}.tmp")
            os.replace(cache + f".{os.getpid()}.json", cache + ".json")
            os.replace(cache + f".{os.getpid()}.tmp", cache)
        return _load(out)
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)


def _load(path):
    with open(path + ".json") as f:
        meta = json.load(f)
    return passes(read_exr(path), meta["view_layer"]), meta


def pixel_world_xy(meta, res):
    """World (x, y) of each pixel centre (res, res, 2), rows bottom to top, for an ortho
    camera looking straight down."""
    m = np.array(meta["camera_matrix"])
    s = meta["ortho_scale"]
    c = (np.arange(res) + 0.5) / res - 0.5
    gx, gy = np.meshgrid(c * s, c * s)
    local = np.stack([gx, gy, np.zeros_like(gx), np.ones_like(gx)], axis=-1)
    return (local @ m.T)[..., :2]
