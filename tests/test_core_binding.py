"""The binding refuses what it cannot hand the core faithfully, with a ValueError or TypeError
naming the field, and a property-based fuzz of rsm_render.core.render (shapes, dtypes, values,
sizes, aliasing) finds no input that crashes it.

RSM_FUZZ_EXAMPLES sets how many inputs the fuzz tries (default 150; .ci/run gives it more,
against the extension built with AddressSanitizer).
"""

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import core_scenes as cs
from rsm_render import _core, core

SMALL = dict(width=16, height=16, aa_samples=1, samples=4, map_size=8, shadow_map_size=32)


@pytest.fixture(scope="module")
def scene():
    return cs.cornell_box("spot")


class _FalseThatRaises:
    def __bool__(self):
        raise ZeroDivisionError("truth test failed")


def test_an_exception_in_the_progress_truth_test_propagates(scene):
    # Before: the exception was left set with the interpreter lock released, and surfaced
    # later as a SystemError elsewhere.
    with pytest.raises(ZeroDivisionError, match="truth test failed"):
        core.render(scene, SMALL, progress=lambda fraction: _FalseThatRaises())
    core.render(scene, SMALL, progress=lambda fraction: False)  # the interpreter is sound


@pytest.mark.parametrize("key,value,pattern", [
    ("samples", 1e200, r"samples .*32-bit integer"),
    ("aa_samples", -2.0**40, r"aa_samples .*32-bit integer"),
    ("radius", 1e39, r"radius .*32-bit float"),
    ("prune_radiance", -1e39, r"prune_radiance .*32-bit float"),
    ("width", 1e200, r"width .*whole number"),
    ("height", float("nan"), r"height .*whole number"),
    ("map_size", 2.5, r"map_size .*whole number"),
])
def test_out_of_range_settings_are_refused_by_name(scene, key, value, pattern):
    with pytest.raises(ValueError, match=pattern):
        core.render(scene, dict(SMALL, **{key: value}))


def test_indices_that_would_wrap_are_refused(scene):
    tris = scene["triangles"].astype(np.int64)
    tris[0, 0] = 2**32  # as uint32: 0, a valid vertex
    with pytest.raises(ValueError, match=r"triangles.*4294967296"):
        core.render(dict(scene, triangles=tris), SMALL)
    mats = np.array(scene["tri_material"], dtype=np.int64)  # a copy: the fixture is shared
    mats[0] = -2**32  # as int32: 0
    with pytest.raises(ValueError, match=r"tri_material"):
        core.render(dict(scene, tri_material=mats), SMALL)


def test_float_indices_are_refused(scene):
    with pytest.raises(TypeError, match=r"tri_material.*integers"):
        core.render(dict(scene, tri_material=np.asarray(scene["tri_material"]) + 0.7), SMALL)
    with pytest.raises(TypeError, match=r"triangles.*integers"):
        core.render(dict(scene, triangles=np.asarray(scene["triangles"], dtype=np.float64)), SMALL)


def test_outputs_that_alias_are_refused(scene):
    packed = core.pack_scene(scene)
    s = dict(core.DEFAULT_SETTINGS, **SMALL)
    n = 16 * 16
    # An output inside a scene array.
    pos = np.zeros(packed["positions"].size + 4 * n, dtype=np.float32)
    inputs = dict(packed, positions=pos[:packed["positions"].size].reshape(-1, 3))
    inputs["positions"][:] = packed["positions"]
    with pytest.raises(ValueError, match=r"combined shares memory with scene array positions"):
        _core.render(inputs, s, {"combined": pos[-4 * n - 4:-4]}, None)
    # Two outputs over one block.
    block = np.zeros(3 * n + 3, dtype=np.float32)
    with pytest.raises(ValueError, match=r"output direct shares memory with output indirect"):
        _core.render(packed, s, {"direct": block[:3 * n], "indirect": block[3:]}, None)
    # The same array given twice.
    plane = np.zeros(3 * n, dtype=np.float32)
    with pytest.raises(ValueError, match=r"shares memory"):
        _core.render(packed, s, {"direct": plane, "albedo": plane}, None)


# ---- the fuzz ----------------------------------------------------------------------------

DTYPES = [np.float32, np.float64, np.int32, np.int64, np.uint32, np.int8, np.bool_, np.float16]
FLOATS = st.sampled_from([0.0, 0.5, 1.0, -1.0, 3.0, 1e-30, 1e30, 1e39, -1e39, float("nan"),
                          float("inf"), -float("inf"), 2.0**32])
INTS = st.sampled_from([0, 1, 2, 3, -1, 2**31 - 1, 2**31, 2**32, -2**31 - 1, 2**63 - 1])
SETTING_VALUES = {
    "width": st.sampled_from([1, 3, 8, 0, -4, 2.5, 1e200, float("nan"), 70000]),
    "height": st.sampled_from([1, 5, 8, 0, -1, 1e10, float("inf")]),
    "aa_samples": st.sampled_from([1, 2, 4, 0, 257, 1e200, -1e200, 1.5]),
    "samples": st.sampled_from([1, 4, 16, 0, 65537, 1e200, 2**31]),
    "radius": st.sampled_from([0.1, 1.0, 4.0, 0.0, 5.0, 1e39, -1e39, float("nan")]),
    "map_size": st.sampled_from([1, 4, 8, 0, 1e9, -3]),
    "shadow_map_size": st.sampled_from([1, 8, 32, 0, 1e12]),
    "interp_step": st.sampled_from([1, 2, 4, 0, 65]),
    "world_samples": st.sampled_from([1, 16, 4096, 0, 4097, -3]),
    "indirect": st.sampled_from([0, 1, 2, True]),
    "threads": st.sampled_from([0, 1, 2, 300, -1]),
    "prune_radiance": st.sampled_from([0.0, 3e-5, 1e31, -1.0]),
    "memory_limit": st.sampled_from([0.0, 1.0, 1e12, -1.0, float("inf")]),
    "seed": st.sampled_from([0, 7, -5, 2**40]),
    "nonsense": st.sampled_from([1]),
    "film_transparent": st.sampled_from([0, 1, "yes", None, 1j]),
}


@st.composite
def arrays(draw, rows, cols, values):
    """An array of rows x cols (sometimes a wrong shape, size or dtype) filled from values."""
    shape = draw(st.sampled_from([(rows, cols), (rows, cols), (rows, cols + 1), (rows * cols,),
                                  (rows, cols, 1), (0, cols)]))
    dtype = draw(st.sampled_from(DTYPES[:3] if draw(st.booleans()) else DTYPES))
    data = draw(st.lists(values, min_size=int(np.prod(shape)), max_size=int(np.prod(shape))))
    with np.errstate(all="ignore"):
        a = np.array(data, dtype=np.float64).reshape(shape)
        if np.dtype(dtype).kind in "iub":
            a = np.nan_to_num(a, nan=0.0, posinf=0.0, neginf=0.0)
            a = np.clip(a, -2.0**62, 2.0**62)
        a = a.astype(dtype)
    if draw(st.booleans()) and a.ndim == 2 and a.shape[0] > 1:
        a = a[::-1]  # not C-contiguous (pack_scene copies; the binding would refuse)
    return a


@st.composite
def scenes(draw):
    base = cs.cornell_box(draw(st.sampled_from(["spot", "point", "area", "sun"])),
                          ceiling=draw(st.booleans()))
    sc = dict(base)
    nv, nt = len(base["positions"]), len(base["triangles"])
    coords = st.one_of(st.floats(-2, 2, width=32), FLOATS)
    for _ in range(draw(st.integers(0, 3))):
        field = draw(st.sampled_from(["positions", "normals", "triangles", "tri_material",
                                      "mat_albedo", "mat_emission", "lights", "uvs", "colors",
                                      "mat_texture", "mat_flags", "textures", "tex_pixels",
                                      "mat_bsdf", "background", "world", "mat_detail",
                                      "tangents", "tex_alpha_offset", "tex_alpha"]))
        if field in ("positions", "normals"):
            sc[field] = draw(arrays(draw(st.sampled_from([nv, nv - 1, 0, 3])), 3, coords))
        elif field == "triangles":
            sc[field] = draw(arrays(draw(st.sampled_from([nt, 1, 0])), 3,
                                    st.one_of(st.integers(0, nv - 1), INTS)))
        elif field == "tri_material":
            sc[field] = draw(arrays(nt, 1, st.one_of(st.integers(0, 2), INTS, FLOATS))).reshape(-1)
        elif field in ("mat_albedo", "mat_emission", "colors"):
            rows = nv if field == "colors" else 3
            sc[field] = draw(arrays(rows, 3, st.one_of(st.floats(0, 1, width=32), FLOATS)))
        elif field == "uvs":
            sc[field] = draw(arrays(nv, 2, coords))
        elif field in ("mat_texture", "mat_flags"):
            sc[field] = draw(arrays(3, 1, st.one_of(st.integers(-1, 7), INTS))).reshape(-1)
        elif field == "mat_bsdf":
            sc[field] = draw(arrays(draw(st.sampled_from([3, 2])), 11,
                                    st.one_of(st.integers(0, 1).map(float),
                                              st.floats(0, 1, width=32), FLOATS)))
        elif field == "textures":
            sc[field] = draw(arrays(1, 6, st.one_of(st.integers(0, 4), INTS)))
        elif field == "tex_pixels":
            sc[field] = draw(arrays(draw(st.sampled_from([4, 16, 0])), 3,
                                    st.one_of(st.floats(0, 1, width=32), FLOATS)))
        elif field == "lights":
            lights = np.array(base["lights"], dtype=np.float64)
            for _ in range(draw(st.integers(1, 4))):
                col = draw(st.integers(0, lights.shape[1] - 1))
                lights[0, col] = draw(st.one_of(FLOATS, st.integers(-3, 3).map(float)))
            sc[field] = lights.astype(draw(st.sampled_from([np.float32, np.float64])))
        elif field in ("background", "world"):
            sc[field] = draw(st.lists(FLOATS, min_size=3, max_size=3))
        elif field == "mat_detail":  # surface detail (csrc/rsm_surface.c)
            sc[field] = draw(arrays(draw(st.sampled_from([3, 2])), len(core.DETAIL_COLUMNS),
                                    st.one_of(st.integers(-1, 4).map(float),
                                              st.floats(0, 1, width=32), FLOATS)))
        elif field == "tangents":
            sc[field] = draw(arrays(draw(st.sampled_from([nv, 3])), 4,
                                    st.one_of(st.floats(-1, 1, width=32), FLOATS)))
        elif field == "tex_alpha_offset":
            sc[field] = draw(arrays(1, 1, st.one_of(st.integers(-1, 4), INTS))).reshape(-1)
        elif field == "tex_alpha":
            sc[field] = draw(arrays(draw(st.sampled_from([4, 16, 0])), 1,
                                    st.one_of(st.floats(0, 1, width=32), FLOATS))).reshape(-1)
    return sc


@st.composite
def settings_dicts(draw):
    s = dict(SMALL)
    for key in draw(st.lists(st.sampled_from(sorted(SETTING_VALUES)), max_size=4, unique=True)):
        s[key] = draw(SETTING_VALUES[key])
    return s


def _progress(kind):
    if kind == "none":
        return None
    if kind == "raises":
        def progress(fraction):
            raise KeyError("from progress")
        return progress
    if kind == "bad_truth":
        return lambda fraction: _FalseThatRaises()
    if kind == "cancel":
        return lambda fraction: True
    return lambda fraction: np.array([1, 2]) if kind == "ambiguous" else None


# What a refused input may raise: the binding's errors, the cancel, and the callback's own.
REFUSALS = (ValueError, TypeError, MemoryError, OverflowError, core.Cancelled, KeyError,
            ZeroDivisionError)

FUZZ = settings(max_examples=int(os.environ.get("RSM_FUZZ_EXAMPLES", "150")), deadline=None,
                suppress_health_check=list(HealthCheck), derandomize="RSM_FUZZ_EXAMPLES" not in os.environ)


@FUZZ
@given(sc=scenes(), s=settings_dicts(),
       kind=st.sampled_from(["none", "raises", "bad_truth", "cancel", "ambiguous", "plain"]),
       outputs=st.sampled_from([None, ["combined"], ["depth", "shadow"], []]))
def test_fuzz_render_never_crashes(sc, s, kind, outputs):
    try:
        r = core.render(sc, s, progress=_progress(kind), outputs=outputs)
    except REFUSALS:
        return
    for name in outputs if outputs is not None else ("combined",):
        assert r[name].dtype == np.float32


@FUZZ
@given(s=settings_dicts(), data=st.data())
def test_fuzz_raw_planes_never_crash(s, data):
    """The binding itself, with planes of any dtype, size and overlap."""
    packed = core.pack_scene(cs.cornell_box("spot"))
    n = 16 * 16
    block = np.zeros(8 * n + 64, dtype=np.float32)
    planes = {}
    for name, c in (("combined", 4), ("direct", 3), ("depth", 1), ("shadow", 1)):
        if not data.draw(st.booleans()):
            continue
        how = data.draw(st.sampled_from(["own", "block", "short", "float64", "readonly",
                                          "strided", "input"]))
        if how == "own":
            planes[name] = np.zeros(c * n, dtype=np.float32)
        elif how == "block":
            start = data.draw(st.integers(0, 64))
            planes[name] = block[start:start + c * n]
        elif how == "short":
            planes[name] = np.zeros(c * n - 1, dtype=np.float32)
        elif how == "float64":
            planes[name] = np.zeros(c * n)
        elif how == "readonly":
            planes[name] = np.zeros(c * n, dtype=np.float32)
            planes[name].flags.writeable = False
        elif how == "strided":
            planes[name] = np.zeros(2 * c * n, dtype=np.float32)[::2]
        else:
            planes[name] = packed["positions"].reshape(-1)
    if data.draw(st.booleans()):
        planes["bogus"] = np.zeros(n, dtype=np.float32)
    try:
        _core.render(packed, dict(core.DEFAULT_SETTINGS, **s), planes, None)
    except REFUSALS:
        return
