"""The C core seen from Python: scene arrays in, image arrays out. No bpy here.

This module is importable from any CPython 3.11 with numpy (tests, benchmarks) and is what
the Blender side (``export.py``/``engine.py``) calls. It only shapes arrays; every check that
matters is done again by the C core, which names the field and value of anything it refuses.

Conventions (the same as Blender's and Cycles'):
- world space in metres, right-handed, Z up; the camera looks down its local -Z, +Y up;
- colours are linear scene-referred RGB;
- light strength is ``color * energy``: watts for point, spot and area lights (Cycles' units:
  point and spot have intensity P/(4*pi) W/sr, an area light has radiance P/(4*A)), W/m^2 of
  irradiance facing the light for a sun;
- images come back with **row 0 at the bottom**, as Blender's render result stores them.

Scene dict (arrays are converted to the dtypes below, C-contiguous):
    positions     float32 (V, 3)  world-space vertex positions
    normals       float32 (V, 3)  shading normals per vertex (unit length)
    triangles     uint32  (T, 3)  vertex indices
    tri_material  int32   (T,)    index into the material arrays
    mat_albedo    float32 (M, 3)  diffuse albedo, each channel in [0, 1]
    mat_emission  float32 (M, 3)  emitted radiance, W/(m^2 sr), >= 0
    lights        float32 (L, len(LIGHT_COLUMNS)), rows made with ``light_row``
  optional (left out or None: none):
    uvs           float32 (V, 2)  texture coordinates per vertex
    colors        float32 (V, 3)  linear vertex colours in [0, 1]
    mat_texture   int32   (M,)    texture index per material, -1 for none: the albedo is
                                  mat_albedo times the texture at the point's UV
    mat_flags     int32   (M,)    MAT_VERTEX_COLOR (albedo times the vertex colour),
                                  MAT_HOLDOUT (a hole in the image, alpha 0, as Cycles'),
                                  MAT_CAMERA_HIDDEN (unseen by the camera; still shadows and
                                  bounces light), or-ed
    mat_bsdf      float32 (M, len(BSDF_COLUMNS)) per material what it reflects besides its
                                  diffuse colour (csrc/rsm.h's RSM_BSDF_COLUMNS): the diffuse
                                  lobe (DIFFUSE_LAMBERT, DIFFUSE_BURLEY: Blender 3.x's
                                  Principled diffuse), the roughness, a specular lobe (SPEC_*)
                                  and its inputs; rows from bsdf_row
    textures      int32   (N, len(TEXTURE_COLUMNS)) offset (in texels into tex_pixels),
                                  width, height, extension (TEX_REPEAT, TEX_EXTEND, TEX_CLIP),
                                  interpolation (TEX_LINEAR, TEX_CLOSEST), srgb (0/1: the
                                  texels are sRGB-encoded); rows from texture_row
    tex_pixels    float32 (P, 3)  RGB texels in [0, 1] of all textures, each image row-major,
                                  row 0 at the bottom (Blender's image order)
    mat_program   int32   (M,)    offset of each material's program in `program`, -1 for
                                  none: the albedo is mat_albedo times the program's colour
    program       int32   (W,)    the programs' words (csrc/rsm_program.h; compiled from the
                                  shader nodes by shader_program.py)
    prog_uvs      float32 (K, V, 2) the UV maps programs read (their UV opcode's index)
    prog_generated, prog_object  float32 (V, 3)  Generated and Object texture coordinates
    mat_detail    float32 (M, len(DETAIL_COLUMNS)) per material its shading normal (a Normal
                                  Map in NORMAL_TANGENT, NORMAL_OBJECT or NORMAL_WORLD space, or
                                  NORMAL_BUMP) and its alpha; rows from detail_row
    tangents      float32 (V, 4)  unit world tangent and bitangent sign per vertex (needed by
                                  tangent-space normal maps)
    tex_alpha_offset int32 (N,)   where each texture's alpha plane starts in tex_alpha, -1 none
    tex_alpha     float32 (A,)    alphas in [0, 1] of the textures whose alpha is read
    camera        dict: to_world float (4, 4) camera-to-world matrix, ortho bool,
                  plane (left, right, bottom, top) of the image plane at distance 1 for a
                  perspective camera (shift and sensor fit included) or in metres for an
                  orthographic one, clip (start, end) in metres
    background    3 floats, the radiance the camera sees where there is no geometry
    world         3 floats (optional, default black), the radiance of a constant world that
                  lights the surfaces, W/(m^2 sr): shadowed by the scene, into Diffuse Direct
    world_map     optional float (H, W, 3) equirectangular world map (Blender's Environment
                  Texture layout, row 0 at the bottom): then the camera sees background x map
                  and the surfaces are lit by world x map
    world_map_rotation  optional (3, 3): lookup direction = this @ world direction (a rotation)

Settings dict: any key of ``DEFAULT_SETTINGS``; unknown keys are refused.
"""

import math
import numbers

import numpy as np

from . import _core

LIGHT_POINT, LIGHT_SPOT, LIGHT_SUN, LIGHT_AREA = 0, 1, 2, 3
AREA_RECTANGLE, AREA_ELLIPSE = 0, 1

TEX_REPEAT, TEX_EXTEND, TEX_CLIP = 0, 1, 2
TEX_LINEAR, TEX_CLOSEST = 0, 1
MAT_VERTEX_COLOR, MAT_HOLDOUT, MAT_CAMERA_HIDDEN = 1, 2, 4
TEXTURE_COLUMNS = ("offset", "width", "height", "extension", "interpolation", "srgb")
assert len(TEXTURE_COLUMNS) == _core.TEXTURE_STRIDE
DIFFUSE_LAMBERT, DIFFUSE_BURLEY = 0, 1
SPEC_NONE, SPEC_PRINCIPLED_3, SPEC_PRINCIPLED_4, SPEC_GLOSSY_3, SPEC_GLOSSY_4 = 0, 1, 2, 3, 4
BSDF_COLUMNS = ("model", "roughness", "spec_model", "spec_weight", "metallic", "specular", "ior",
                "tint_r", "tint_g", "tint_b", "multiscatter")
assert len(BSDF_COLUMNS) == _core.BSDF_STRIDE
# Surface detail (csrc/rsm.h's RSM_DETAIL_COLUMNS): shading normals and alpha.
NORMAL_NONE, NORMAL_TANGENT, NORMAL_OBJECT, NORMAL_WORLD, NORMAL_BUMP = 0, 1, 2, 3, 4
TERMINATOR_NONE, TERMINATOR_3X, TERMINATOR_4X = 0, 1, 2
# mat_detail's normal_texture and alpha_texture: the material program's output (csrc/rsm.h).
DETAIL_PROGRAM = -2
DETAIL_COLUMNS = ("normal_space", "normal_texture", "normal_strength", "normal_r", "normal_g",
                  "normal_b", "strength_mix", "bump_distance", "bump_step", "terminator", "obj_00", "obj_01", "obj_02",
                  "obj_10", "obj_11", "obj_12", "obj_20", "obj_21", "obj_22", "alpha",
                  "alpha_texture")
assert len(DETAIL_COLUMNS) == _core.DETAIL_STRIDE

# Material programs (csrc/rsm_program.h): (name, operand signature, enum names) per opcode.
PROGRAM_OPS = tuple(_core.PROGRAM_OPS)
PROGRAM_HEADER, PROGRAM_TABLE = _core.PROGRAM_HEADER, _core.PROGRAM_TABLE
PROGRAM_MAX_REGS = _core.PROGRAM_MAX_REGS

# Column names of the lights array, in the C core's order (one source of truth: csrc/rsm.h).
LIGHT_COLUMNS = tuple(_core.LIGHT_COLUMNS)
DEFAULT_SETTINGS = dict(_core.DEFAULT_SETTINGS)
Cancelled = _core.Cancelled


def available_memory():
    """Bytes this process can still allocate: the least of MemAvailable and the room left in
    its memory cgroups (v2 and v1), less an eighth and at least 256 MiB; 0 when unknown. The
    core's default memory_limit, read when a render starts."""
    return _core.available_memory()


SKY_PARAMETERS = ("sun_elevation", "sun_rotation", "sun_size", "sun_intensity", "altitude",
                  "air_density", "dust_density", "ozone_density", "sun_disc")


def sky_map(params, width, height, threads=0):
    """The Sky Texture node's Nishita sky as an equirectangular world map (csrc/rsm.h,
    rsm_sky_map): (pixels float32 (height, width, 3), row 0 at the bottom, linear RGB before the
    Background's strength; {"sun_direction": unit world vector, "sun_irradiance": RGB W/m^2 of
    its disc on a surface facing it}). params: every name of SKY_PARAMETERS (angles in
    radians, as the node's properties). Raises ValueError naming a refused parameter."""
    pixels = np.zeros((int(height), int(width), 3), dtype=np.float32)
    info = _core.sky_map({name: params[name] for name in SKY_PARAMETERS}, pixels, int(width),
                         int(height), int(threads))
    return pixels, info


def sky_preetham_map(sun_direction, turbidity, width, height, threads=0):
    """The Sky Texture node's Preetham sky as an equirectangular world map, as sky_map's (no
    sun disc): pixels float32 (height, width, 3). sun_direction: the node's (any length but
    0); turbidity: the node's. Raises ValueError naming a refused value."""
    pixels = np.zeros((int(height), int(width), 3), dtype=np.float32)
    _core.sky_preetham_map(tuple(float(c) for c in sun_direction), float(turbidity), pixels,
                           int(width), int(height), int(threads))
    return pixels


def handback_bytes(width, height, pass_channels=()):
    """What handing a render's pixels to Blender allocates beside the core: Blender's render
    result (4 floats of Combined per pixel and each pass's channels) and the engine's
    contiguous copy of each pass, with one temporary of it."""
    return width * height * 4 * (2 * (4 + sum(pass_channels)) + 3 * len(pass_channels))

_IMAGE_PLANES = {  # output name -> channels
    "combined": 4, "direct": 3, "indirect": 3, "emission": 3, "albedo": 3, "normal": 3,
    "depth": 1, "shadow": 1, "glossy_direct": 3, "glossy_color": 3,
}


def light_row(type, power, position=(0.0, 0.0, 0.0), matrix=None, **fields):
    """One row of the lights array.

    type: LIGHT_POINT, LIGHT_SPOT, LIGHT_SUN or LIGHT_AREA.
    power: RGB ``color * energy`` (W, or W/m^2 for a sun).
    matrix: the light's 4x4 world matrix (its -Z is where it points, +X and +Y span an area
    light); its translation overrides ``position``. Without it the light points down -Z.
    fields: any other column by name: radius (m; for a sun the angle in radians), spot_size
    (rad), spot_blend, size_x, size_y (m), shape (AREA_RECTANGLE or AREA_ELLIPSE),
    use_shadow (0/1), use_rsm (0/1), map_size (texels, 0 = the scene setting), spot_cos (0/1:
    spot intensity times the cosine of the angle to its axis, as Cycles did before 4.0).
    """
    row = np.zeros(len(LIGHT_COLUMNS), dtype=np.float32)
    col = {name: i for i, name in enumerate(LIGHT_COLUMNS)}
    m = np.eye(4) if matrix is None else np.asarray(matrix, dtype=np.float64)
    axis_x = m[:3, 0] / max(np.linalg.norm(m[:3, 0]), 1e-30)
    axis_y = m[:3, 1] / max(np.linalg.norm(m[:3, 1]), 1e-30)
    axis_z = m[:3, 2] / max(np.linalg.norm(m[:3, 2]), 1e-30)
    pos = m[:3, 3] if matrix is not None else np.asarray(position, dtype=np.float64)
    values = {
        "type": type, "use_shadow": 1.0, "use_rsm": 1.0, "spot_size": np.pi / 4,
        "spot_blend": 0.15, "size_x": 0.25, "size_y": 0.25,
    }
    values.update(fields)
    for name, value in values.items():
        if name not in col:
            raise ValueError(f"light_row: unknown light field {name!r}")
        row[col[name]] = value
    row[col["power_r"]:col["power_r"] + 3] = power
    row[col["pos_x"]:col["pos_x"] + 3] = pos
    row[col["dir_x"]:col["dir_x"] + 3] = -axis_z
    row[col["axis_x_x"]:col["axis_x_x"] + 3] = axis_x
    row[col["axis_y_x"]:col["axis_y_x"] + 3] = axis_y
    return row


def _integers(array, dtype, name):
    """array as integers of dtype, refusing what the conversion would change: floats (a
    material index 1.7 would become 1) and values outside dtype's range (a vertex index 2^32
    would wrap to 0, a valid index)."""
    a = np.asarray(array)
    if a.size == 0:
        return a.astype(dtype)
    if a.dtype.kind not in "iu":
        raise TypeError(f"scene[{name!r}] must hold integers, not {a.dtype}")
    info = np.iinfo(dtype)
    lo, hi = int(a.min()), int(a.max())
    if lo < info.min or hi > info.max:
        bad = lo if lo < info.min else hi
        raise ValueError(f"scene[{name!r}] holds {bad}, outside the range of {np.dtype(dtype)} "
                         f"[{info.min}, {info.max}]")
    return a.astype(dtype, copy=False)


def _as(array, dtype, shape_tail, name):
    if np.issubdtype(dtype, np.integer):
        array = _integers(array, dtype, name)
    a = np.ascontiguousarray(array, dtype=dtype)
    if a.size == 0:
        a = a.reshape((0,) + shape_tail)
    if a.ndim != 1 + len(shape_tail) or a.shape[1:] != shape_tail:
        raise ValueError(f"scene[{name!r}] must have shape (N, {', '.join(map(str, shape_tail))})"
                         f" but has shape {a.shape}")
    return a


def texture_row(offset, width, height, extension=TEX_REPEAT, interpolation=TEX_LINEAR,
                srgb=False):
    """One row of the textures array. srgb: the texels are sRGB-encoded (an 8-bit sRGB image),
    decoded to linear after interpolation, as Cycles does."""
    return np.array([offset, width, height, extension, interpolation, int(bool(srgb))],
                    dtype=np.int32)


def bsdf_row(model=DIFFUSE_LAMBERT, roughness=0.5, spec_model=SPEC_NONE, spec_weight=1.0,
             metallic=0.0, specular=0.5, ior=1.5, tint=(1.0, 1.0, 1.0), multiscatter=False):
    """One row of the mat_bsdf array (the columns of csrc/rsm.h's RSM_BSDF_COLUMNS)."""
    return np.array([model, roughness, spec_model, spec_weight, metallic, specular, ior,
                     *tint, int(bool(multiscatter))], dtype=np.float32)


def detail_row(normal_space=NORMAL_NONE, normal_texture=-1, normal_strength=1.0,
               normal_color=(0.5, 0.5, 1.0), strength_mix=False, bump_distance=1.0,
               bump_step=0.0, terminator=TERMINATOR_NONE, object_matrix=None, alpha=1.0, alpha_texture=-1):
    """One row of the mat_detail array (csrc/rsm.h's RSM_DETAIL_COLUMNS). object_matrix: the
    3 x 3 transform of an object-space normal to world space (identity when None);
    bump_distance negative for an inverted Bump."""
    obj = np.eye(3) if object_matrix is None else np.asarray(object_matrix, dtype=np.float64)
    return np.array([normal_space, normal_texture, normal_strength, *normal_color,
                     int(bool(strength_mix)), bump_distance, bump_step, terminator,
                     *obj.reshape(9), alpha,
                     alpha_texture], dtype=np.float32)


def _optional(scene, name, dtype, shape_tail):
    value = scene.get(name)
    if value is None:
        return None
    if not shape_tail:
        if np.issubdtype(dtype, np.integer):
            value = _integers(value, dtype, name)
        return np.ascontiguousarray(value, dtype=dtype).reshape(-1)
    return _as(value, dtype, shape_tail, name)


def pack_scene(scene):
    """Scene dict -> dict of contiguous arrays of the dtypes the core takes."""
    cam = scene["camera"]
    return {
        "uvs": _optional(scene, "uvs", np.float32, (2,)),
        "colors": _optional(scene, "colors", np.float32, (3,)),
        "mat_texture": _optional(scene, "mat_texture", np.int32, ()),
        "mat_flags": _optional(scene, "mat_flags", np.int32, ()),
        "mat_bsdf": _optional(scene, "mat_bsdf", np.float32, (len(BSDF_COLUMNS),)),
        "textures": _optional(scene, "textures", np.int32, (len(TEXTURE_COLUMNS),)),
        "tex_pixels": _optional(scene, "tex_pixels", np.float32, (3,)),
        "mat_program": _optional(scene, "mat_program", np.int32, ()),
        "program": _optional(scene, "program", np.int32, ()),
        "prog_uvs": _prog_uvs(scene),
        "prog_generated": _optional(scene, "prog_generated", np.float32, (3,)),
        "prog_object": _optional(scene, "prog_object", np.float32, (3,)),
        "mat_detail": _optional(scene, "mat_detail", np.float32, (len(DETAIL_COLUMNS),)),
        "tangents": _optional(scene, "tangents", np.float32, (4,)),
        "tex_alpha_offset": _optional(scene, "tex_alpha_offset", np.int32, ()),
        "tex_alpha": _optional(scene, "tex_alpha", np.float32, ()),
        "positions": _as(scene["positions"], np.float32, (3,), "positions"),
        "normals": _as(scene["normals"], np.float32, (3,), "normals"),
        "triangles": _as(scene["triangles"], np.uint32, (3,), "triangles"),
        "tri_material": np.ascontiguousarray(_integers(scene["tri_material"], np.int32,
                                                       "tri_material")).reshape(-1),
        "mat_albedo": _as(scene["mat_albedo"], np.float32, (3,), "mat_albedo"),
        "mat_emission": _as(scene["mat_emission"], np.float32, (3,), "mat_emission"),
        "lights": _as(scene.get("lights", np.zeros((0, len(LIGHT_COLUMNS)))), np.float32,
                      (len(LIGHT_COLUMNS),), "lights"),
        "cam_to_world": np.ascontiguousarray(cam["to_world"], dtype=np.float32).reshape(16),
        "cam_ortho": bool(cam.get("ortho", False)),
        "cam_plane": np.ascontiguousarray(cam["plane"], dtype=np.float32).reshape(4),
        "cam_clip": np.ascontiguousarray(cam.get("clip", (0.1, 100.0)),
                                         dtype=np.float32).reshape(2),
        "background": np.ascontiguousarray(scene.get("background", (0.0, 0.0, 0.0)),
                                           dtype=np.float32).reshape(3),
        "world": np.ascontiguousarray(scene.get("world", (0.0, 0.0, 0.0)),
                                      dtype=np.float32).reshape(3),
        **_world_map(scene),
    }


def _prog_uvs(scene):
    """prog_uvs (K, V, 2) -> the binding's (K * V, 2) rows, or None."""
    value = scene.get("prog_uvs")
    if value is None:
        return None
    return _as(np.asarray(value, dtype=np.float32).reshape(-1, 2), np.float32, (2,), "prog_uvs")


def program_fold(code, regs):
    """Runs material-program code that reads no texture or vertex input (csrc/rsm_program.h)
    over the float32 register file regs, in place; ValueError names a bad word."""
    _core.program_fold({"code": np.ascontiguousarray(code, dtype=np.int32), "regs": regs})


def _world_map(scene):
    """The world map's arrays for the binding: (H, W, 3) texels, row 0 at the bottom, and its
    rotation (identity when not given); nothing when the scene has no map."""
    m = scene.get("world_map")
    if m is None:
        return {}
    m = np.asarray(m)
    if m.ndim != 3 or m.shape[2] != 3:
        raise ValueError(f"world_map must be (height, width, 3), got shape {m.shape}")
    return {"world_map": np.ascontiguousarray(m, dtype=np.float32).reshape(-1, 3),
            "world_map_size": np.array([m.shape[1], m.shape[0]], dtype=np.float32),
            "world_map_rotation": np.ascontiguousarray(
                scene.get("world_map_rotation", np.eye(3)), dtype=np.float32).reshape(9)}


def _settings(settings):
    s = dict(DEFAULT_SETTINGS)
    for key, value in (settings or {}).items():
        if key not in s:
            raise ValueError(f"unknown setting {key!r}")
        s[key] = value
    for key in ("width", "height"):  # the image size shapes the planes made here
        v = s[key]
        if (isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v)
                or v != math.floor(v) or not -2**31 <= v < 2**31):
            raise ValueError(f"setting {key} = {v!r} must be a whole number of pixels")
    return s


def check_settings(settings):
    """Refuses settings out of range (ValueError) or a render whose image and maps alone would
    not fit in memory (MemoryError, saying how much it needs and what to lower), before any
    scene is exported."""
    s = _settings(settings)
    _core.check_size(int(s["width"]), int(s["height"]), s)


def render(scene, settings=None, progress=None, outputs=None):
    """Render a scene dict with a settings dict; returns a dict of images, stats and plan.

    progress: optional callable(fraction in [0, 1]) -> bool, called from this thread a few
    times a second while the core runs (the GIL is released meanwhile); return True to cancel,
    which raises ``Cancelled``.
    outputs: names of the image planes wanted (default all of ``_IMAGE_PLANES``); each is a
    float32 array of shape (height, width, channels) ((height, width) for one channel).

    Raises ValueError naming the field and value of bad input, MemoryError when the render
    would not fit in memory (checked before allocating), Cancelled when cancelled.
    """
    s = _settings(settings)
    w, h = int(s["width"]), int(s["height"])
    names = list(_IMAGE_PLANES) if outputs is None else list(outputs)
    planes = {}
    for name in names:
        if name not in _IMAGE_PLANES:
            raise ValueError(f"unknown output {name!r}")
    if w > 0 and h > 0:
        _core.check_size(w, h, s)  # refuses a render that would not fit, before allocating
        for name in names:
            c = _IMAGE_PLANES[name]
            planes[name] = np.zeros((h, w, c) if c > 1 else (h, w), dtype=np.float32)
    result = _core.render(pack_scene(scene), s, planes, progress)
    result.update(planes)
    return result
