"""The README's screenshot of a comparison report (examples/compare_report.png), as a new user
would make the report: build examples/make_user_scene.py's file, run the comparison command on
it, and photograph the page with a headless browser.

    .venv/bin/python tools/report_screenshot.py [--res 320] [--samples 256] [--rebuild]
        [--out examples/compare_report.png]

Needs the bpy module in this Python and Chromium (``apt-get install chromium``; only this tool
uses it). The file, the report and the reference cache go to examples/out/. The figures and
times on the page are those of this run on this machine.
"""

import argparse
import os
import shutil
import subprocess
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT_DIR = os.path.join(REPO, "examples", "out")
WINDOW = (1400, 2400)  # the browser window in CSS pixels: the page's width, and all of it


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--res", type=int, default=320, help="the scene's width in pixels")
    p.add_argument("--samples", type=int, default=256,
                   help="the Cycles reference's samples (the file's are 32)")
    p.add_argument("--rebuild", action="store_true",
                   help="build the .blend again (a new file: its references are rendered again)")
    p.add_argument("--out", default=os.path.join(REPO, "examples", "compare_report.png"))
    a = p.parse_args()
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if not browser:
        sys.exit("report_screenshot.py: needs Chromium (apt-get install chromium)")
    blend = os.path.join(OUT_DIR, "user_scene", "user_scene.blend")
    report = os.path.join(OUT_DIR, "user_scene-rsm-compare")
    if a.rebuild or not os.path.exists(blend):  # kept: the references are cached by its bytes
        subprocess.run([sys.executable, os.path.join(REPO, "examples", "make_user_scene.py"),
                        blend, "--res", str(a.res)], check=True)
    env = dict(os.environ, PYTHONPATH=os.path.join(REPO, "addon"))
    subprocess.run([sys.executable, "-m", "rsm_render.compare", blend, "--bounces", "1",
                    "--samples", str(a.samples), "--denoise", "-o", report, "--cache",
                    os.path.join(OUT_DIR, "cache")], check=True, env=env)
    page = os.path.join(report, "report.html")
    subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                    f"--window-size={WINDOW[0]},{WINDOW[1]}", f"--screenshot={a.out}",
                    f"file://{page}"], check=True, capture_output=True)
    trim_bottom(a.out)
    print(f"Wrote {a.out} from {page}")


def trim_bottom(path, margin=16):
    """Cut the page's empty background below its last line of content."""
    import numpy as np
    import OpenImageIO as oiio
    pixels = oiio.ImageBuf(path).get_pixels(oiio.UINT8)[..., :3]
    background = pixels[-1, 0]
    rows = np.flatnonzero((pixels != background).any(axis=(1, 2)))
    keep = min(pixels.shape[0], int(rows[-1]) + 1 + margin) if rows.size else pixels.shape[0]
    out = oiio.ImageBuf(np.ascontiguousarray(pixels[:keep]))
    if not out.write(path):
        raise RuntimeError(f"could not write {path}: {out.geterror()}")


if __name__ == "__main__":
    main()
