"""The world's export (addon/rsm_render/export.py, world_radiance) in both Blenders: a constant
Background's colour x strength, Cycles' world ray visibility (Camera, Diffuse), and an
Environment Texture's map, its Mapping rotation (Vector and Texture types) and an 8-bit sRGB
image decoded to linear; a Principled BSDF's Emission Color x Strength, which makes its
mesh an emitter; and the Sky Texture (Nishita and Preetham read, the rest warned about)."""

import json
import math
import textwrap

import numpy as np
import pytest

import blender_harness as bh

pytestmark = pytest.mark.blender

# What both scripts start with: the add-on registered, an empty world with its Background.
PRELUDE = bh.ADDON_SCRIPT_HEAD + textwrap.dedent('''
    world = bpy.data.worlds.new("W")
    world.use_nodes = True
    nodes, links = world.node_tree.nodes, world.node_tree.links
    background = nodes["Background"]
    results = {}
''')

SCRIPT = PRELUDE + textwrap.dedent('''
    warnings = []
    background.inputs["Color"].default_value = (0.2, 0.4, 0.6, 1.0)
    background.inputs["Strength"].default_value = 2.0

    def read(name):
        d = export.world_radiance(world, warnings.append)
        results[name] = {k: np.asarray(v).tolist() for k, v in d.items()}

    read("constant")
    world.cycles_visibility.diffuse = False
    read("diffuse_off")
    world.cycles_visibility.diffuse = True
    world.cycles_visibility.camera = False
    read("camera_off")
    world.cycles_visibility.camera = True

    # An 8-bit sRGB image of 4 x 2 texels, each its own value, under a Mapping node.
    image = bpy.data.images.new("Env", 4, 2, alpha=False, float_buffer=False)
    pixels = np.zeros((2, 4, 4), np.float32)
    pixels[..., 0] = np.linspace(0.0, 1.0, 8).reshape(2, 4)
    pixels[..., 3] = 1.0
    image.pixels.foreach_set(pixels.ravel())
    env = nodes.new("ShaderNodeTexEnvironment")
    env.image = image
    mapping = nodes.new("ShaderNodeMapping")
    mapping.vector_type = "VECTOR"
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, math.radians(90.0))
    links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    links.new(env.outputs["Color"], background.inputs["Color"])
    read("environment")
    mapping.vector_type = "TEXTURE"
    read("environment_texture_type")
    results["srgb_values"] = np.asarray(image.pixels[:]).reshape(2, 4, 4)[..., 0].tolist()
    # A Principled BSDF that emits: an emitter of Emission Color x Emission Strength.
    mat = bpy.data.materials.new("Glow")
    mat.use_nodes = True
    principled = mat.node_tree.nodes["Principled BSDF"]
    color = "Emission Color" if bpy.app.version >= (4, 0, 0) else "Emission"
    principled.inputs[color].default_value = (1.0, 0.5, 0.25, 1.0)
    principled.inputs["Emission Strength"].default_value = 4.0
    results["principled_emission"] = list(export.material_closure(mat, warnings.append).emission)
    results["warnings"] = warnings
    with open(out, "w") as f:
        json.dump(results, f)
    sys.stdout.flush()
    os._exit(0)
''')


def _srgb_to_linear(v):
    v = np.asarray(v, dtype=np.float64)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def _run(blender, tmp_path, script_text):
    """Run a script in Blender and return the results it wrote."""
    return json.loads(bh.run_script(blender, tmp_path, script_text, "world.json").read_text())


def test_world_export(blender, tmp_path):
    r = _run(blender, tmp_path, SCRIPT)
    lit = [0.4, 0.8, 1.2]
    np.testing.assert_allclose(r["constant"]["background"], lit, rtol=1e-6)
    np.testing.assert_allclose(r["constant"]["world"], lit, rtol=1e-6)
    assert "world_map" not in r["constant"]
    # Ray visibility: Diffuse off, the world lights nothing; Camera off, it is not seen.
    np.testing.assert_allclose(r["diffuse_off"]["world"], 0.0)
    np.testing.assert_allclose(r["diffuse_off"]["background"], lit, rtol=1e-6)
    np.testing.assert_allclose(r["camera_off"]["background"], 0.0)
    np.testing.assert_allclose(r["camera_off"]["world"], lit, rtol=1e-6)
    # The map: the strength is its multiplier, the texels decoded from sRGB, the rotation the
    # Mapping node's (a quarter turn about z), inverted for the Texture type.
    e = r["environment"]
    np.testing.assert_allclose(e["world"], [2.0] * 3)
    m = np.asarray(e["world_map"])
    assert m.shape == (2, 4, 3)
    np.testing.assert_allclose(m[..., 0], _srgb_to_linear(r["srgb_values"]), atol=1e-6)
    quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(e["world_map_rotation"], quarter, atol=1e-6)
    np.testing.assert_allclose(r["environment_texture_type"]["world_map_rotation"], quarter.T,
                               atol=1e-6)
    np.testing.assert_allclose(r["principled_emission"], [4.0, 2.0, 1.0], rtol=1e-6)
    assert not r["warnings"], r["warnings"]
    assert math.isfinite(float(np.sum(m)))


SKY_SCRIPT = PRELUDE + textwrap.dedent('''
    background.inputs["Strength"].default_value = 0.25
    sky = nodes.new("ShaderNodeTexSky")
    sky.sky_type = "NISHITA"
    values = dict(sun_disc=True, sun_size=math.radians(1.5), sun_intensity=0.7,
                  sun_elevation=math.radians(20.0), sun_rotation=math.radians(45.0),
                  altitude=500.0, air_density=1.2, dust_density=2.0, ozone_density=0.8)
    for name, value in values.items():
        setattr(sky, name, value)
    links.new(sky.outputs["Color"], background.inputs["Color"])

    def read(name):
        warnings = []
        d = export.world_radiance(world, warnings.append)
        m = d.get("world_map")
        results[name] = {
            "world": list(d["world"]), "background": list(d["background"]),
            "has_map": m is not None, "shape": None if m is None else list(m.shape),
            "rotation": None if m is None else np.asarray(d["world_map_rotation"]).tolist(),
            "warnings": warnings}
        return d

    d = read("nishita")
    # The node's own values, as Blender stores them (float32), through the core directly.
    params = {k: float(getattr(sky, k)) for k in core.SKY_PARAMETERS}
    expected, info = core.sky_map(params, *export.SKY_MAP_SIZE)
    results["nishita"]["map_equal"] = bool(np.array_equal(d["world_map"], expected))
    results["nishita"]["sun"] = info
    results["nishita"]["params"] = params
    # A Mapping node: its link ignored while the disc hides the Vector input, read without it.
    mapping = nodes.new("ShaderNodeMapping")
    mapping.vector_type = "VECTOR"
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, math.radians(90.0))
    links.new(mapping.outputs["Vector"], sky.inputs[0])
    read("mapping_with_disc")
    sky.sun_disc = False
    read("mapping_no_disc")
    sky.texture_mapping.rotation = (0.0, 0.0, 0.3)
    read("texture_mapping")
    sky.texture_mapping.rotation = (0.0, 0.0, 0.0)
    links.new(nodes.new("ShaderNodeValue").outputs[0], background.inputs["Strength"])
    read("strength_linked")
    links.remove(background.inputs["Strength"].links[0])
    for value, name in ((float("nan"), "strength_nan"), (float("inf"), "strength_inf")):
        background.inputs["Strength"].default_value = value
        read(name)
    background.inputs["Strength"].default_value = 1.0
    sky.sky_type = "PREETHAM"
    sky.sun_direction = (0.3, -0.6, 0.5)
    sky.turbidity = 3.5
    d = read("PREETHAM")
    expected = core.sky_preetham_map(tuple(sky.sun_direction), sky.turbidity,
                                     *export.SKY_MAP_SIZE)
    results["PREETHAM"]["map_equal"] = bool(np.array_equal(d["world_map"], expected))
    sky.sun_direction = (0.0, 0.0, 0.0)
    read("preetham_no_direction")
    sky.sky_type = "HOSEK_WILKIE"
    read("HOSEK_WILKIE")
    with open(out, "w") as f:
        json.dump(results, f)
    sys.stdout.flush()
    os._exit(0)
''')


def test_sky_export(blender, tmp_path):
    """The Sky Texture: every Nishita input read (the map is the core's sky of the node's
    values), the Background's strength its multiplier, a Mapping node's rotation on a sky
    without its disc (and none where Blender turns the Vector input off, as Cycles then reads
    the view direction), the Preetham sky read, Hosek-Wilkie and the unsupported inputs warned
    about, a non-finite strength read as a black world with a warning."""
    r = _run(blender, tmp_path, SKY_SCRIPT)
    n = r["nishita"]
    assert n["has_map"] and n["map_equal"], n
    assert not n["warnings"], n["warnings"]
    np.testing.assert_allclose(n["world"], [0.25] * 3, rtol=1e-6)
    np.testing.assert_allclose(n["background"], [0.25] * 3, rtol=1e-6)
    np.testing.assert_allclose(n["rotation"], np.eye(3))
    # Each input read as set (float32 in Blender).
    for name, value in (("sun_size", math.radians(1.5)), ("sun_intensity", 0.7),
                        ("sun_elevation", math.radians(20.0)), ("altitude", 500.0),
                        ("air_density", 1.2), ("dust_density", 2.0), ("ozone_density", 0.8),
                        ("sun_rotation", math.radians(45.0)), ("sun_disc", 1.0)):
        assert n["params"][name] == pytest.approx(value, rel=1e-6), name
    e, a = math.radians(20.0), math.radians(45.0)
    np.testing.assert_allclose(n["sun"]["sun_direction"],
                               [math.cos(e) * math.sin(a), math.cos(e) * math.cos(a),
                                math.sin(e)], atol=1e-5)
    assert min(n["sun"]["sun_irradiance"]) > 0.0
    # The Mapping node: no Vector input with the disc (Blender hides it), a quarter turn without.
    assert not r["mapping_with_disc"]["warnings"]
    np.testing.assert_allclose(r["mapping_with_disc"]["rotation"], np.eye(3))
    quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(r["mapping_no_disc"]["rotation"], quarter, atol=1e-6)
    assert not r["mapping_no_disc"]["warnings"]
    assert any("texture mapping" in w for w in r["texture_mapping"]["warnings"])
    assert any("Strength input is driven" in w for w in r["strength_linked"]["warnings"])
    for name in ("strength_nan", "strength_inf"):
        s = r[name]
        assert s["has_map"] and any("non-finite" in w for w in s["warnings"]), s
        np.testing.assert_allclose(s["world"], 0.0)
        np.testing.assert_allclose(s["background"], 0.0)
    # Preetham: the core's sky of the node's sun direction and turbidity; a direction of no
    # length refused by the core, named in a warning, the world black.
    p = r["PREETHAM"]
    assert p["has_map"] and p["map_equal"] and not p["warnings"], p
    np.testing.assert_allclose(p["world"], [1.0] * 3)
    z = r["preetham_no_direction"]
    assert any("sun_direction" in w for w in z["warnings"]), z["warnings"]
    np.testing.assert_allclose(z["world"], 0.0)
    h = r["HOSEK_WILKIE"]
    assert not h["has_map"]
    assert any("Hosek-Wilkie" in w and "not supported" in w for w in h["warnings"]), h["warnings"]
