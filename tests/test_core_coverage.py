"""An emitter's edge in view (csrc/rsm_coverage.h): its pixels take the share of the pixel the
emitter covers, measured at 256 points, not in steps of 1 / aa_samples. An
emissive strip over a black background, seen straight on by an orthographic camera one metre
per pixel, against the exact coverage; pixels away from an emitter's edge are as before."""

import numpy as np
import pytest

from rsm_render import core
import core_scenes as cs

RES = 8  # pixels a side; the camera sees [-4, 4] m each way


def _strip(x0, x1, angle_deg=0.0, emission=1.0):
    """An emissive strip from x = x0 to x1 (m) and 40 m long, turned by angle_deg about the
    view axis, at z = 0 under an orthographic camera looking down from z = 5."""
    b = cs.SceneBuilder()
    m = b.material((0.0, 0.0, 0.0), (emission,) * 3)
    a = np.radians(angle_deg)
    u, v = np.array([np.cos(a), np.sin(a), 0.0]), np.array([-np.sin(a), np.cos(a), 0.0])
    b.quad(tuple(x0 * u - 20.0 * v), tuple((x1 - x0) * u), tuple(40.0 * v), m, subdivide=2)
    return b.scene(cs.orthographic((0, 0, 5), (0, 0, 0), RES / 2, clip=(0.1, 10.0)))


def _exact_coverage(x0, x1, angle_deg, n=512):
    """Each pixel's share inside the strip, by n x n points a pixel."""
    a = np.radians(angle_deg)
    s = (np.arange(RES * n) + 0.5) / n - RES / 2
    X, Y = np.meshgrid(s, s, indexing="xy")  # row 0 at the bottom, as the planes
    along = X * np.cos(a) + Y * np.sin(a)
    inside = ((along >= x0) & (along <= x1)).astype(np.float64)
    return inside.reshape(RES, n, RES, n).mean(axis=(1, 3))


@pytest.mark.parametrize("angle", [0.0, 30.0, 60.0])
def test_emitter_edge_takes_its_share_of_the_pixel(angle):
    """At the default 16 camera samples, the strip's edge pixels against the exact share: RMS
    error at most 0.015 (measured 0.0000, 0.0096 and 0.014 at 0, 30 and 60 degrees), at most half
    that of the camera samples alone (the same strip not emitting, its Diffuse Color pass:
    0.021, 0.025 and 0.038); a pixel none of whose camera samples hit the strip keeps its
    share of 0 (at most 1/16 of it, measured 0.055); every pixel wholly inside or outside is
    exactly 1 or 0, and alpha 1 everywhere."""
    x0, x1 = -2.7, 1.45
    settings = {"width": RES, "height": RES}
    sc = _strip(x0, x1, angle)
    r = core.render(sc, settings)
    plain = core.render(dict(sc, mat_albedo=np.ones((1, 3)), mat_emission=np.zeros((1, 3))), settings)
    exact = _exact_coverage(x0, x1, angle)
    edge = (exact > 0.0) & (exact < 1.0)
    got, samples = r["emission"][..., 0].astype(np.float64), plain["albedo"][..., 0]
    rms = float(np.sqrt(np.mean((got - exact)[edge] ** 2)))
    rms_samples = float(np.sqrt(np.mean((samples - exact)[edge] ** 2)))
    print(f"angle {angle}: {int(edge.sum())} edge pixels, RMS error {rms:.4f} "
          f"(camera samples {rms_samples:.4f}), largest {np.abs(got - exact)[edge].max():.4f}")
    assert edge.sum() >= RES  # both edges cross every row
    assert rms <= 0.015 and rms <= 0.5 * rms_samples
    assert np.abs(got - exact)[edge].max() <= 1.0 / 16.0
    assert np.array_equal(got[~edge], exact[~edge])
    np.testing.assert_allclose(r["combined"][..., 3], 1.0, rtol=1e-6)


def test_a_pixel_within_one_emitter_is_untouched():
    """Two emitters of the same radiance side by side (a panel split in two) are one light
    to the eye: their shared edge is not measured finer, and its pixels are exactly Le."""
    b = cs.SceneBuilder()
    m = b.material((0.0, 0.0, 0.0), (2.0, 2.0, 2.0))
    b.quad((-5.0, -5.0, 0.0), (5.3, 0.0, 0.0), (0.0, 10.0, 0.0), m)
    b.quad((0.3, -5.0, 0.0), (4.7, 0.0, 0.0), (0.0, 10.0, 0.0), m)
    sc = b.scene(cs.orthographic((0, 0, 5), (0, 0, 0), RES / 2, clip=(0.1, 10.0)))
    r = core.render(sc, {"width": RES, "height": RES, "aa_samples": 4})
    assert np.array_equal(r["emission"], np.full_like(r["emission"], 2.0))
