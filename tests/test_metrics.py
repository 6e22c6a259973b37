"""The comparison figures of the add-on (addon/rsm_render/metrics.py) without Blender: the
display-difference share that Blender 3.4's Python (no OpenImageIO) computes in numpy is
OpenImageIO's, and the PNGs the reports show hold the pixels they were given."""

import numpy as np
import OpenImageIO as oiio
import pytest

from rsm_render import metrics


def test_display_difference_share_in_numpy_is_openimageio_s():
    rng = np.random.default_rng(3)
    ref = rng.uniform(0.0, 1.2, (37, 53, 4)).astype(np.float32)  # some pixels over 1: clamped
    for scale in (1.0, 1.01, 1.05):
        noisy = ref * np.float32(scale) + rng.normal(0, 0.01, ref.shape).astype(np.float32)
        by_oiio = metrics.fail_share(noisy, ref, use_oiio=True)
        by_numpy = metrics.fail_share(noisy, ref, use_oiio=False)
        assert by_numpy[0] == by_oiio[0], scale
        assert by_numpy[1:] == pytest.approx(by_oiio[1:], rel=1e-6), scale
        assert 0.0 < by_numpy[0] < 1.0, scale  # neither all nor no pixels: the test can fail


def test_png_holds_the_pixels_top_row_first(tmp_path):
    rng = np.random.default_rng(4)
    pixels = rng.integers(0, 256, (5, 7, 3), dtype=np.uint8)  # not square
    path = str(tmp_path / "rgb.png")
    metrics.write_png(pixels, path)
    np.testing.assert_array_equal(oiio.ImageBuf(path).get_pixels(oiio.UINT8), pixels)


def test_display8_puts_the_bottom_row_last():
    image = np.zeros((2, 3, 4), dtype=np.float32)
    image[0, 0, 0] = 1.0  # bottom left, as Blender stores rows
    d = metrics.display8(image)
    assert d.shape == (2, 3, 3) and d[1, 0, 0] == 255 and d[0, 0, 0] == 0
