"""How far an image is from a reference: the figures every comparison with Cycles reports.

One implementation for the project's tests (tests/blender_harness.py, tests/render_report.py),
its benchmarks (bench/) and the comparison command and pytest plugin of the add-on
(compare.py, testing.py), so that a report's figures are the tests' figures. No bpy here, and
only numpy is required: OpenImageIO and flip-evaluator are used where this Python has them
(the venv), and Blender 3.4's Python, which has neither, gets the same display-difference
share from numpy (tested equal) and no FLIP.

Images are float arrays (H, W, >= 3) of linear scene-referred RGB(A), rows bottom to top as
Blender's render result stores them.
"""

import struct
import zlib

import numpy as np

FAIL_DIFF = 0.016   # display value difference that makes a pixel fail (Blender's oiiotool --fail)
AMPLIFY = 16.0      # the gain of a difference image (as Blender's render test report)


def _rgb(image):
    return np.asarray(image, dtype=np.float64)[..., :3]


def rel_rmse(image, reference):
    """RMSE over all pixels and the three colour channels, divided by the reference's mean."""
    a, b = _rgb(image), _rgb(reference)
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.mean(b))


def mean_ratio(image, reference):
    """Mean of the image's RGB over the reference's."""
    return float(np.mean(_rgb(image)) / np.mean(_rgb(reference)))


def mean_bias(image, reference):
    """Mean of the image over the reference's, minus one (0.05: 5 % too bright)."""
    return mean_ratio(image, reference) - 1.0


def srgb(linear):
    """Linear RGB -> sRGB-encoded values in [0, 1] (what the Standard view shows)."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def display8(image):
    """Linear RGB(A) float (H, W, >=3), rows bottom to top -> uint8 (H, W, 3) sRGB display
    values (the Standard view transform, clamped), rows top to bottom (as a PNG stores them)."""
    return np.round(srgb(_rgb(image))[::-1] * 255.0).astype(np.uint8)


def _display_difference_numpy(a8, b8, fail):
    diff = np.abs(a8.astype(np.float64) - b8) / 255.0
    return (int(np.count_nonzero((diff > fail).any(axis=-1))), float(diff.mean()),
            float(diff.max()))


def _display_difference_oiio(a8, b8, fail):
    import OpenImageIO as oiio
    a, b = (oiio.ImageBuf(np.ascontiguousarray(p, dtype=np.float32) / 255.0) for p in (a8, b8))
    res = oiio.ImageBufAlgo.compare(a, b, fail, fail)
    return int(res.nfail), float(res.meanerror), float(res.maxerror)


def fail_share(image, reference, fail=FAIL_DIFF, use_oiio=None):
    """(share of pixels whose 8-bit display values differ by more than ``fail`` in a channel,
    mean and max display difference), as Blender's render tests measure with oiiotool.

    By OpenImageIO's ImageBufAlgo.compare where it imports (use_oiio None or True), else by the
    same arithmetic in numpy."""
    a8, b8 = display8(image), display8(reference)
    if use_oiio is None:
        try:
            import OpenImageIO  # noqa: F401
            use_oiio = True
        except ImportError:
            use_oiio = False
    measure = _display_difference_oiio if use_oiio else _display_difference_numpy
    nfail, mean_err, max_err = measure(a8, b8, fail)
    return nfail / (a8.shape[0] * a8.shape[1]), mean_err, max_err


def flip_available():
    try:
        import flip_evaluator  # noqa: F401
    except ImportError:
        return False
    return True


def flip_error(image, reference):
    """Mean LDR-FLIP (0 identical, 1 most different) of the sRGB images, or NaN without
    flip-evaluator."""
    if not flip_available():
        return float("nan")
    import flip_evaluator
    a = np.ascontiguousarray(srgb(_rgb(image)), dtype=np.float32)
    b = np.ascontiguousarray(srgb(_rgb(reference)), dtype=np.float32)
    _, mean, _ = flip_evaluator.evaluate(b, a, "LDR", inputsRGB=True, applyMagma=False)
    return float(mean)


def difference8(image, reference, amplify=AMPLIFY):
    """|image - reference| of the 8-bit display values times ``amplify``, uint8 (H, W, 3), rows
    top to bottom."""
    a8, b8 = display8(image), display8(reference)
    return np.clip(np.abs(a8.astype(np.float64) - b8) * amplify, 0, 255).astype(np.uint8)


def compare(image, reference):
    """The figures of one comparison: rel_rmse, bias, mean_ratio, fail_share (the share of
    pixels off by more than FAIL_DIFF in display value), display_mean_diff,
    display_max_diff and flip (NaN where flip-evaluator is missing)."""
    share, mean_err, max_err = fail_share(image, reference)
    return {"rel_rmse": rel_rmse(image, reference), "bias": mean_bias(image, reference),
            "mean_ratio": mean_ratio(image, reference), "fail_share": share,
            "display_mean_diff": mean_err, "display_max_diff": max_err,
            "flip": flip_error(image, reference)}


def write_png(pixels8, path):
    """Write uint8 (H, W, 3) RGB pixels, rows top to bottom, as an 8-bit PNG (zlib only, so
    that any Python can write the report's images)."""
    pixels8 = np.ascontiguousarray(pixels8, dtype=np.uint8)
    height, width, channels = pixels8.shape
    if channels != 3:
        raise ValueError(f"write_png: {channels} channels, expected RGB")
    rows = np.hstack([np.zeros((height, 1), dtype=np.uint8),
                      pixels8.reshape(height, width * 3)])

    def chunk(kind, data):
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)  # 8-bit RGB
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header)
                + chunk(b"IDAT", zlib.compress(rows.tobytes(), 6)) + chunk(b"IEND", b""))
