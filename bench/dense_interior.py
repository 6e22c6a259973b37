"""Issue 16's dense interior: a 250k-triangle hall of columns and arches under a barrel
vault, lit by one sun through its windows (tests/blender/dense_scenes.py), rendered at
256 x 256 in Blender 4.5 with the RSM defaults, export to pixels, and where the time goes.

    .venv/bin/python bench/dense_interior.py [--repeat 5] [--cycles]

Prints the median render's whole time, its export, core and hand-back, and the core's
stages; with --cycles, Cycles at 16 samples (one diffuse bounce, no denoiser) on the same
scene beside it, in the same run.
"""

import argparse
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import perf  # noqa: E402

TARGET_S = 0.4  # issue 16: export to pixels, Blender 4.5, 256 x 256


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--cycles", action="store_true", help="also Cycles at 16 samples")
    args = ap.parse_args()
    spec = {"scene": "hall", "module": "dense_scenes", "res": [256, 256], "repeat": args.repeat}
    rsm = perf.blender_run(dict(spec, engine="RSM"))
    st = rsm["stats"]
    print(f"Hall, {rsm['triangles']} triangles, 256 x 256, RSM defaults, Blender 4.5 "
          f"(median of {args.repeat}):")
    print(f"  render {rsm['render_s']:.3f} s (target {TARGET_S} s): export {rsm['export_s']:.3f} s, "
          f"core {rsm['core_s']:.3f} s, hand-back {rsm['handback_s']:.3f} s")
    stages = [(k[len("time_"):], st[k]) for k in perf.STAGES[:-1] + ("time_bounces", "time_total")
              if st.get(k)]
    print("  core stages: " + ", ".join(f"{name} {t:.3f}" for name, t in stages))
    print(f"  peak memory {rsm['peak_rss'] / 2**20:.0f} MiB")
    if args.cycles:
        cyc = perf.blender_run(dict(spec, engine="CYCLES", bounces=1, samples=16, repeat=1))
        print(f"  Cycles 16 spp, 1 bounce, no denoiser: {cyc['render_s']:.3f} s, "
              f"{cyc['render_s'] / rsm['render_s']:.1f}x the RSM render")


if __name__ == "__main__":
    main()
