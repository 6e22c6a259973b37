"""The Sky Texture's export (addon/rsm_render/export.py, world_sky through world_radiance) in
both Blenders: every Nishita input read (the map is the core's sky of the node's values), the
Background's strength its multiplier, a Mapping node's rotation on a sky without its disc (and
none where Blender turns the Vector input off, as Cycles then reads the view direction), the
Preetham sky read (its sun direction and turbidity), Hosek-Wilkie and the
unsupported inputs warned about, and a non-finite strength read as a black world
with a warning."""

import json
import math
import subprocess
import textwrap

import numpy as np
import pytest

import blender_harness as bh

pytestmark = pytest.mark.blender

SCRIPT = textwrap.dedent('''
    import json, math, os, sys
    import bpy
    import numpy as np
    repo, out = sys.argv[sys.argv.index("--") + 1:]
    sys.path[:0] = [os.path.join(repo, "addon")]
    if "--factory-startup" not in sys.argv:
        bpy.ops.wm.read_factory_settings(use_empty=True)
    import rsm_render
    from rsm_render import core, export
    rsm_render.register()
    world = bpy.data.worlds.new("W")
    world.use_nodes = True
    nodes, links = world.node_tree.nodes, world.node_tree.links
    background = nodes["Background"]
    background.inputs["Strength"].default_value = 0.25
    sky = nodes.new("ShaderNodeTexSky")
    sky.sky_type = "NISHITA"
    values = dict(sun_disc=True, sun_size=math.radians(1.5), sun_intensity=0.7,
                  sun_elevation=math.radians(20.0), sun_rotation=math.radians(45.0),
                  altitude=500.0, air_density=1.2, dust_density=2.0, ozone_density=0.8)
    for name, value in values.items():
        setattr(sky, name, value)
    links.new(sky.outputs["Color"], background.inputs["Color"])
    results = {}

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
    script = tmp_path / "sky_check.py"
    script.write_text(SCRIPT)
    out = tmp_path / "sky.json"
    run = subprocess.run(bh.script_command(blender, str(script), bh.REPO, str(out)),
                         capture_output=True, text=True, timeout=300, cwd=bh.REPO)
    assert run.returncode == 0, (run.stdout + run.stderr)[-4000:]
    r = json.loads(out.read_text())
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
