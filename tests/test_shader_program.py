"""The material program compiler (addon/rsm_render/shader_program.py) in both Blenders: each
node's constant folding against the formula of Cycles' node (the folded value is the core's
own evaluator run at compile time), both versions' Mix and Separate/Combine nodes, the
programs a varying graph compiles to (and the fast path a plain texture keeps), what the
export adds for them, and the warning that names a node it cannot evaluate.
"""

import colorsys
import json
import textwrap

import numpy as np
import pytest

import blender_harness as bh
from test_core_programs import blend as _blend, lerp

pytestmark = pytest.mark.blender

SCRIPT = bh.ADDON_SCRIPT_HEAD + textwrap.dedent('''
    warnings = []
    table = export.MaterialTable(warnings.append)
    out_rows = {}

    def graph(name):
        mat = bpy.data.materials.new(name)
        mat.use_nodes = True
        nodes, links = mat.node_tree.nodes, mat.node_tree.links
        nodes.clear()
        bsdf = nodes.new("ShaderNodeBsdfDiffuse")
        output = nodes.new("ShaderNodeOutputMaterial")
        links.new(bsdf.outputs[0], output.inputs["Surface"])
        return mat, nodes, links, bsdf

    def finish(name, mat):
        row = table.material_id(mat)
        program = table.program[row]
        out_rows[name] = {"albedo": table.arrays()[0][row].tolist(), "texture": table.texture[row],
                          "program": None if program is None else program.words.tolist(),
                          "generated": bool(program and program.uses_generated),
                          "object": bool(program and program.uses_object)}

    def rgb(nodes, c):
        n = nodes.new("ShaderNodeRGB")
        n.outputs[0].default_value = (*c, 1.0)
        return n.outputs[0]

    def ident(sockets, identifier):
        return next(s for s in sockets if s.identifier == identifier)

    A, B = (0.8, 0.4, 0.2), (0.5, 0.6, 0.9)
    # MixRGB (3.x's node, still readable in 4.x), every blend at factor 0.6.
    for blend in ("MIX", "MULTIPLY", "SCREEN", "OVERLAY", "DODGE", "BURN", "HUE", "SOFT_LIGHT",
                  "LINEAR_LIGHT", "DIVIDE", "VALUE"):
        mat, nodes, links, bsdf = graph("MixRGB" + blend)
        mix = nodes.new("ShaderNodeMixRGB")
        mix.blend_type = blend
        mix.inputs["Fac"].default_value = 0.6
        links.new(rgb(nodes, A), mix.inputs["Color1"])
        links.new(rgb(nodes, B), mix.inputs["Color2"])
        links.new(mix.outputs[0], bsdf.inputs["Color"])
        finish("mixrgb_" + blend, mat)
    # The Mix node (3.4 on): RGBA with an unclamped factor 1.3, FLOAT into the colour.
    mat, nodes, links, bsdf = graph("MixNode")
    mix = nodes.new("ShaderNodeMix")
    mix.data_type = "RGBA"
    mix.blend_type = "SUBTRACT"
    mix.clamp_factor = False
    ident(mix.inputs, "Factor_Float").default_value = 1.3
    links.new(rgb(nodes, A), ident(mix.inputs, "A_Color"))
    links.new(rgb(nodes, (0.1, 0.05, 0.1)), ident(mix.inputs, "B_Color"))
    links.new(ident(mix.outputs, "Result_Color"), bsdf.inputs["Color"])
    finish("mix_rgba_unclamped", mat)
    mat, nodes, links, bsdf = graph("MixFloat")
    mix = nodes.new("ShaderNodeMix")
    mix.data_type = "FLOAT"
    ident(mix.inputs, "Factor_Float").default_value = 0.25
    ident(mix.inputs, "A_Float").default_value = 0.2
    ident(mix.inputs, "B_Float").default_value = 0.6
    links.new(ident(mix.outputs, "Result_Float"), bsdf.inputs["Color"])
    finish("mix_float", mat)
    # Hue/Saturation/Value.
    mat, nodes, links, bsdf = graph("HSV")
    hsv = nodes.new("ShaderNodeHueSaturation")
    hsv.inputs["Hue"].default_value = 0.2
    hsv.inputs["Saturation"].default_value = 1.5
    hsv.inputs["Value"].default_value = 0.9
    hsv.inputs["Fac"].default_value = 0.8
    links.new(rgb(nodes, A), hsv.inputs["Color"])
    links.new(hsv.outputs[0], bsdf.inputs["Color"])
    finish("hsv", mat)
    # Invert -> Gamma -> Bright/Contrast.
    mat, nodes, links, bsdf = graph("Chain")
    inv, gam, bc = (nodes.new(k) for k in ("ShaderNodeInvert", "ShaderNodeGamma",
                                           "ShaderNodeBrightContrast"))
    inv.inputs["Fac"].default_value = 0.7
    gam.inputs["Gamma"].default_value = 2.2
    bc.inputs["Bright"].default_value = 0.05
    bc.inputs["Contrast"].default_value = 0.5
    links.new(rgb(nodes, A), inv.inputs["Color"])
    links.new(inv.outputs[0], gam.inputs["Color"])
    links.new(gam.outputs[0], bc.inputs["Color"])
    links.new(bc.outputs[0], bsdf.inputs["Color"])
    finish("invert_gamma_bright", mat)
    # ColorRamp (Ease, three stops) at a colour's luminance; its value from Blender beside.
    mat, nodes, links, bsdf = graph("Ramp")
    ramp = nodes.new("ShaderNodeValToRGB")
    ramp.color_ramp.interpolation = "EASE"
    ramp.color_ramp.elements.new(0.4).color = (0.9, 0.1, 0.2, 1.0)
    links.new(rgb(nodes, A), ramp.inputs["Fac"])
    links.new(ramp.outputs["Color"], bsdf.inputs["Color"])
    finish("ramp", mat)
    luma = 0.2126 * A[0] + 0.7152 * A[1] + 0.0722 * A[2]
    ramp_blender = list(ramp.color_ramp.evaluate(luma))[:3]
    # RGB Curves: the combined curve lifted in the middle, red pulled down.
    mat, nodes, links, bsdf = graph("Curves")
    curves = nodes.new("ShaderNodeRGBCurve")
    curves.mapping.curves[3].points.new(0.5, 0.7)
    curves.mapping.curves[0].points.new(0.5, 0.3)
    curves.mapping.update()
    links.new(rgb(nodes, A), curves.inputs["Color"])
    links.new(curves.outputs[0], bsdf.inputs["Color"])
    finish("curves", mat)
    m = curves.mapping
    m.initialize()
    curves_blender = [m.evaluate(m.curves[3], m.evaluate(m.curves[k], A[k])) for k in range(3)]
    # Math (power, clamped) of a colour (its luminance) and a value.
    mat, nodes, links, bsdf = graph("Math")
    mth = nodes.new("ShaderNodeMath")
    mth.operation = "POWER"
    mth.use_clamp = True
    links.new(rgb(nodes, A), mth.inputs[0])
    mth.inputs[1].default_value = 0.5
    links.new(mth.outputs[0], bsdf.inputs["Color"])
    finish("math_power", mat)
    # An overflow folded (exp(1000)): the largest float, not infinity, and white.
    mat, nodes, links, bsdf = graph("Overflow")
    mth = nodes.new("ShaderNodeMath")
    mth.operation = "EXPONENT"
    mth.inputs[0].default_value = 1000.0
    links.new(mth.outputs[0], bsdf.inputs["Color"])
    finish("math_overflow", mat)
    # Vector Math: cross product of two vectors, as a colour.
    mat, nodes, links, bsdf = graph("VMath")
    vm = nodes.new("ShaderNodeVectorMath")
    vm.operation = "CROSS_PRODUCT"
    vm.inputs[0].default_value = (0.2, 0.1, 0.7)
    vm.inputs[1].default_value = (0.3, 0.9, 0.1)
    links.new(vm.outputs["Vector"], bsdf.inputs["Color"])
    finish("vmath_cross", mat)
    # Separate HSV of a colour into Combine RGB (H, S, V as R, G, B), each version's nodes.
    if bpy.app.version >= (4, 0, 0):
        sep, comb = nodes_pair = ("ShaderNodeSeparateColor", "ShaderNodeCombineColor")
    else:
        sep, comb = ("ShaderNodeSeparateHSV", "ShaderNodeCombineRGB")
    mat, nodes, links, bsdf = graph("SepComb")
    s_node, c_node = nodes.new(sep), nodes.new(comb)
    if bpy.app.version >= (4, 0, 0):
        s_node.mode = "HSV"
    links.new(rgb(nodes, A), s_node.inputs[0])
    for k in range(3):
        links.new(s_node.outputs[k], c_node.inputs[k])
    links.new(c_node.outputs[0], bsdf.inputs["Color"])
    finish("separate_hsv", mat)
    # Varying graphs: a plain texture (the fast path), a texture through Mapping (a
    # program reading the active UV map), a checker on Generated, a gradient on Object.
    img = bpy.data.images.new("T", 4, 4)
    mat, nodes, links, bsdf = graph("Plain")
    tex = nodes.new("ShaderNodeTexImage")
    tex.image = img
    links.new(tex.outputs["Color"], bsdf.inputs["Color"])
    finish("plain_texture", mat)
    mat, nodes, links, bsdf = graph("Mapped")
    tex = nodes.new("ShaderNodeTexImage")
    tex.image = img
    mapping = nodes.new("ShaderNodeMapping")
    mapping.inputs["Scale"].default_value = (3, 3, 1)
    uvmap = nodes.new("ShaderNodeUVMap")
    uvmap.uv_map = "Second"
    links.new(uvmap.outputs[0], mapping.inputs["Vector"])
    links.new(mapping.outputs[0], tex.inputs["Vector"])
    links.new(tex.outputs["Color"], bsdf.inputs["Color"])
    finish("mapped_texture", mat)
    mat, nodes, links, bsdf = graph("Checker")
    links.new(nodes.new("ShaderNodeTexChecker").outputs["Color"], bsdf.inputs["Color"])
    finish("checker_generated", mat)
    mat, nodes, links, bsdf = graph("Gradient")
    grad = nodes.new("ShaderNodeTexGradient")
    tc = nodes.new("ShaderNodeTexCoord")
    links.new(tc.outputs["Object"], grad.inputs["Vector"])
    links.new(grad.outputs["Color"], bsdf.inputs["Color"])
    finish("gradient_object", mat)
    # A node the compiler does not evaluate: a Noise Texture into a Mix.
    mat, nodes, links, bsdf = graph("Noisy")
    mix = nodes.new("ShaderNodeMixRGB")
    mix.inputs["Fac"].default_value = 0.5
    mix.inputs["Color1"].default_value = (0.2, 0.2, 0.2, 1)
    links.new(nodes.new("ShaderNodeTexNoise").outputs["Color"], mix.inputs["Color2"])
    links.new(mix.outputs[0], bsdf.inputs["Color"])
    finish("noise_fallback", mat)
    # The extra outputs: a Principled Alpha (an image's alpha, halved) and a Normal Map's
    # Color (the image's colour), compiled beside the colour into one program.
    from rsm_render import shader_program
    mat, nodes, links, bsdf = graph("Outputs")
    principled = nodes.new("ShaderNodeBsdfPrincipled")
    normal_map = nodes.new("ShaderNodeNormalMap")
    tex = nodes.new("ShaderNodeTexImage")
    tex.image = img
    half = nodes.new("ShaderNodeMath")
    half.operation = "MULTIPLY"
    half.inputs[1].default_value = 0.5
    links.new(tex.outputs["Alpha"], half.inputs[0])
    links.new(half.outputs[0], principled.inputs["Alpha"])
    links.new(tex.outputs["Color"], normal_map.inputs["Color"])
    links.new(tex.outputs["Color"], principled.inputs["Base Color"])
    compiler = shader_program.Compiler("Material 'Outputs'", warnings.append, table.textures,
                                       table.uv_index, export._ShaderReader._source)
    constants = [compiler.set_output(name, socket, ()) for name, socket in (
        ("color", principled.inputs["Base Color"]), ("alpha", principled.inputs["Alpha"]),
        ("normal", normal_map.inputs["Color"]))]
    outputs_program = compiler.program().words.tolist()
    with open(out, "w") as f:
        json.dump({"outputs_program": outputs_program,
                   "outputs_constant": [c is not None for c in constants], "rows": out_rows,
                   "warnings": warnings, "uv_names": table.uv_names,
                   "ramp_blender": ramp_blender, "curves_blender": curves_blender,
                   "version": list(bpy.app.version)}, f)
    sys.stdout.flush()
    os._exit(0)
''')

A, B = np.array([0.8, 0.4, 0.2]), np.array([0.5, 0.6, 0.9])
LUMA = np.array([0.2126, 0.7152, 0.0722])


def hsv(c):
    return np.array(colorsys.rgb_to_hsv(*c))


def rgb(h):
    return np.array(colorsys.hsv_to_rgb(*h))


@pytest.fixture(scope="module")
def compiled(request):
    cache = {}

    def get(blender, tmp_path):
        if blender not in cache:
            cache[blender] = json.loads(bh.run_script(blender, tmp_path, SCRIPT,
                                                      "programs.json").read_text())
        return cache[blender]
    return get


def _albedo(r, name):
    row = r["rows"][name]
    assert row["program"] is None, f"{name} should fold to a constant"
    return np.array(row["albedo"])


@pytest.mark.parametrize("mode", ["MIX", "MULTIPLY", "SCREEN", "OVERLAY", "DODGE", "BURN", "HUE",
                                  "SOFT_LIGHT", "LINEAR_LIGHT", "DIVIDE", "VALUE"])
def test_mixrgb_blends_fold(blender, tmp_path, compiled, mode):
    r = compiled(blender, tmp_path)
    expected = np.clip(_blend(mode, 0.6, A, B), 0, 1)
    np.testing.assert_allclose(_albedo(r, "mixrgb_" + mode), expected, atol=1e-5)


def test_mix_node_fold(blender, tmp_path, compiled):
    """The Mix node's unclamped factor (1.3) extrapolates; its FLOAT mode feeds a colour as
    three equal channels."""
    r = compiled(blender, tmp_path)
    sub = lerp(A, A - np.array([0.1, 0.05, 0.1]), 1.3)
    np.testing.assert_allclose(_albedo(r, "mix_rgba_unclamped"), np.clip(sub, 0, 1), atol=1e-5)
    np.testing.assert_allclose(_albedo(r, "mix_float"), np.full(3, lerp(0.2, 0.6, 0.25)), atol=1e-6)


def test_color_nodes_fold(blender, tmp_path, compiled):
    r = compiled(blender, tmp_path)
    h = hsv(A)
    h[0] = (h[0] + 0.2 + 0.5) % 1.0
    h[1] = min(h[1] * 1.5, 1.0)
    h[2] *= 0.9
    np.testing.assert_allclose(_albedo(r, "hsv"), np.clip(lerp(A, rgb(h), 0.8), 0, 1), atol=1e-5)
    x = lerp(A, 1 - A, 0.7) ** 2.2
    np.testing.assert_allclose(_albedo(r, "invert_gamma_bright"),
                               np.clip(1.5 * x + 0.05 - 0.25, 0, 1), atol=1e-5)
    # The ramp's and the curves' tables (256 entries, linear between) against Blender's own
    # evaluation of the node at that point.
    np.testing.assert_allclose(_albedo(r, "ramp"), r["ramp_blender"], atol=2e-3)
    np.testing.assert_allclose(_albedo(r, "curves"), r["curves_blender"], atol=2e-3)
    # Math: a colour into a float input is its luminance.
    np.testing.assert_allclose(_albedo(r, "math_power"), np.full(3, np.sqrt(LUMA @ A)), atol=1e-5)
    np.testing.assert_array_equal(_albedo(r, "math_overflow"), np.ones(3))
    cross = np.cross([0.2, 0.1, 0.7], [0.3, 0.9, 0.1])
    np.testing.assert_allclose(_albedo(r, "vmath_cross"), np.clip(cross, 0, 1), atol=1e-6)
    np.testing.assert_allclose(_albedo(r, "separate_hsv"), hsv(A), atol=1e-5)


def test_varying_graphs_compile_to_programs(blender, tmp_path, compiled):
    """A plain texture keeps the fast path (a texture row, no program); a mapped one, a
    checker and a gradient become programs, reading the UV map by name, Generated and Object
    coordinates as they ask."""
    r = compiled(blender, tmp_path)
    rows = r["rows"]
    assert rows["plain_texture"]["texture"] >= 0 and rows["plain_texture"]["program"] is None
    for name in ("mapped_texture", "checker_generated", "gradient_object"):
        assert rows[name]["program"] is not None and rows[name]["texture"] == -1, name
        assert rows[name]["albedo"] == [1.0, 1.0, 1.0]
    assert r["uv_names"]["Second"] == 0  # the first UV map a program asked for by name
    assert rows["checker_generated"]["generated"] and not rows["checker_generated"]["object"]
    assert rows["gradient_object"]["object"] and not rows["gradient_object"]["generated"]


def test_unsupported_node_falls_back_with_a_warning(blender, tmp_path, compiled):
    """The Noise Texture gives the Mix input its own value (Color2's default grey 0.5), named in
    a warning with the material; the Mix is then constant."""
    r = compiled(blender, tmp_path)
    warned = [w for w in r["warnings"] if "Noise Texture" in w]
    assert len(warned) == 1 and "Material 'Noisy'" in warned[0] and "own value" in warned[0]
    np.testing.assert_allclose(_albedo(r, "noise_fallback"),
                               lerp(np.full(3, 0.2), np.full(3, 0.5), 0.5), atol=1e-6)
    assert [w for w in r["warnings"] if "Noise" not in w] == [], r["warnings"]


def test_alpha_and_normal_colour_outputs(blender, tmp_path, compiled):
    """A program can carry the alpha and the Normal Map's colour beside the colour (header
    words 3, 4 and 5, csrc/rsm_program.h): the image's colour is read once for both, its alpha
    through the Math node. The C tests evaluate such outputs (tests/c/test_program.c)."""
    r = compiled(blender, tmp_path)
    words = r["outputs_program"]
    assert r["outputs_constant"] == [False, False, False]
    color, alpha, normal = words[3:6]
    assert color >= 0 and alpha >= 0 and normal == color


EXPORT_SCRIPT = bh.ADDON_SCRIPT_HEAD + textwrap.dedent('''
    # Two planes side by side facing an orthographic camera above: the left's colour is a
    # colour attribute through Invert, the right's the u of its second UV map (all 0.3) as a
    # grey; both through material programs, exported and rendered by the core.
    warnings = []
    for ob in list(bpy.data.objects):  # the factory startup's cube, camera and light
        bpy.data.objects.remove(ob, do_unlink=True)
    def plane(name, x):
        bpy.ops.mesh.primitive_plane_add(size=1.0, location=(x, 0, 0))
        ob = bpy.context.active_object
        ob.name = name
        return ob
    left, right = plane("Left", -0.6), plane("Right", 0.6)
    attr = left.data.color_attributes.new("Paint", 'FLOAT_COLOR', 'CORNER')
    for d in attr.data:
        d.color = (0.8, 0.4, 0.2, 1.0)
    second = right.data.uv_layers.new(name="Second")
    for d in second.data:
        d.uv = (0.3, 0.9)
    def material(name):
        mat = bpy.data.materials.new(name)
        mat.use_nodes = True
        nodes = mat.node_tree.nodes
        nodes.clear()
        bsdf = nodes.new("ShaderNodeBsdfDiffuse")
        out_node = nodes.new("ShaderNodeOutputMaterial")
        mat.node_tree.links.new(bsdf.outputs[0], out_node.inputs["Surface"])
        return mat, nodes, mat.node_tree.links, bsdf
    mat, nodes, links, bsdf = material("Painted")
    a = nodes.new("ShaderNodeAttribute")
    a.attribute_name = "Paint"
    inv = nodes.new("ShaderNodeInvert")
    links.new(a.outputs["Color"], inv.inputs["Color"])
    links.new(inv.outputs[0], bsdf.inputs["Color"])
    left.data.materials.append(mat)
    mat, nodes, links, bsdf = material("ByName")
    uv = nodes.new("ShaderNodeUVMap")
    uv.uv_map = "Second"
    sep = nodes.new("ShaderNodeSeparateXYZ")
    links.new(uv.outputs[0], sep.inputs[0])
    links.new(sep.outputs[0], bsdf.inputs["Color"])
    right.data.materials.append(mat)
    cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    cam.data.type = 'ORTHO'
    cam.data.ortho_scale = 2.4
    cam.location = (0, 0, 5)
    bpy.context.scene.collection.objects.link(cam)
    bpy.context.scene.camera = cam
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", 'SUN'))
    bpy.context.scene.collection.objects.link(sun)
    sc = export.export_scene(bpy.context.evaluated_depsgraph_get(), warnings.append)
    img = core.render(sc, {"width": 48, "height": 48, "aa_samples": 1, "indirect": 0},
                      outputs=["albedo"])["albedo"]
    with open(out, "w") as f:
        json.dump({"left": img[24, 8].tolist(), "right": img[24, 40].tolist(),
                   "flags": sc["mat_flags"].tolist(),
                   "has": sorted(k for k in sc if k.startswith("prog")),
                   "uv_maps": int(np.asarray(sc["prog_uvs"]).shape[0]), "warnings": warnings}, f)
    sys.stdout.flush()
    os._exit(0)
''')


def test_programs_read_attributes_and_uv_maps_by_name(blender, tmp_path):
    """Exported and rendered: a colour attribute through Invert (1 - colour), and the u of a
    UV map named in a UV Map node (0.3), with only the per-vertex inputs they read exported
    and no vertex-colour flag (the program reads the attribute itself)."""
    r = json.loads(bh.run_script(blender, tmp_path, EXPORT_SCRIPT, "export.json").read_text())
    np.testing.assert_allclose(r["left"], [0.2, 0.6, 0.8], atol=1e-5, err_msg=str(r))
    np.testing.assert_allclose(r["right"], [0.3, 0.3, 0.3], atol=1e-5, err_msg=str(r))
    assert r["has"] == ["prog_uvs", "program"] and r["uv_maps"] == 1
    assert all(f & 1 == 0 for f in r["flags"])
    assert r["warnings"] == [], r["warnings"]
