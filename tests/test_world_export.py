"""The world's export (addon/rsm_render/export.py, world_radiance) in both Blenders: a constant
Background's colour x strength, Cycles' world ray visibility (Camera, Diffuse), and an
Environment Texture's map, its Mapping rotation (Vector and Texture types) and an 8-bit sRGB
image decoded to linear; and a Principled BSDF's Emission Color x Strength, which makes its
mesh an emitter."""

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
    from rsm_render import export
    rsm_render.register()
    warnings = []
    world = bpy.data.worlds.new("W")
    world.use_nodes = True
    nodes, links = world.node_tree.nodes, world.node_tree.links
    background = nodes["Background"]
    background.inputs["Color"].default_value = (0.2, 0.4, 0.6, 1.0)
    background.inputs["Strength"].default_value = 2.0
    results = {}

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


def test_world_export(blender, tmp_path):
    script = tmp_path / "world_check.py"
    script.write_text(SCRIPT)
    out = tmp_path / "world.json"
    run = subprocess.run(bh.script_command(blender, str(script), bh.REPO, str(out)),
                         capture_output=True, text=True, timeout=300, cwd=bh.REPO)
    assert run.returncode == 0, (run.stdout + run.stderr)[-4000:]
    r = json.loads(out.read_text())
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
