"""Time of a render whose materials read a texture or vertex colours, against the same render
with constant albedos.

    .venv/bin/python bench/texture_cost.py [--res 256] [--repeat 5]

The scene is the Cornell box with a point light (tests/core_scenes.cornell_box). The textured
variant gives every material a 64 x 64 white texture (Linear, REPEAT) and the vertex-colour
variant all-white vertex colours, so all three images are the same (printed: the largest
difference); the three run alternately in one process, on one thread, and the medians of
their CPU times (less disturbed by other work on a shared machine than wall time) and their
ratios are printed.
"""

import argparse
import os
import statistics
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [os.path.join(HERE, "..", "addon"), os.path.join(HERE, "..", "tests")]

from rsm_render import core  # noqa: E402
import core_scenes  # noqa: E402


def variants():
    plain = core_scenes.cornell_box(light="point")
    n_mat, n_vert = len(plain["mat_albedo"]), len(plain["positions"])
    rng = np.random.default_rng(0)
    textured = dict(plain, mat_texture=np.zeros(n_mat, np.int32),
                    textures=core.texture_row(0, 64, 64)[None],
                    tex_pixels=np.ones((64 * 64, 3), np.float32),
                    uvs=rng.random((n_vert, 2)).astype(np.float32) * 4.0)
    colored = dict(plain, mat_flags=np.full(n_mat, core.MAT_VERTEX_COLOR, np.int32),
                   colors=np.ones((n_vert, 3), np.float32))
    return {"constant": plain, "texture": textured, "vertex colour": colored}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=256)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    settings = {"width": args.res, "height": args.res, "threads": 1}
    scenes = variants()
    times = {name: [] for name in scenes}
    images = {}
    for _ in range(args.repeat):
        for name, scene in scenes.items():
            t0 = time.process_time()
            images[name] = core.render(scene, settings, outputs=["combined"])["combined"]
            times[name].append(time.process_time() - t0)
    base = statistics.median(times["constant"])
    for name in scenes:
        median = statistics.median(times[name])
        diff = float(np.abs(images[name] - images["constant"]).max())
        print(f"{name:14s} median CPU {median:.3f} s  ratio {median / base:.3f}  "
              f"max |image - constant| {diff:.2e}")


if __name__ == "__main__":
    main()
