"""The surface detail as the add-on exports it (addon/rsm_render/surface_detail.py) in both
Blenders: Normal Map and Bump rows, Blender's tangents (only for meshes whose materials have a
tangent-space map, mirrored objects' signs flipped), alpha from Principled Alpha and
Transparent mixes with the alpha planes of the textures it reads, an Object-space map's object
transform, the warnings for what is not read, and no new arrays at all for a scene without any
of it."""

import json
import textwrap

import pytest

import blender_harness as bh

pytestmark = pytest.mark.blender

HELPERS = bh.ADDON_SCRIPT_HEAD + textwrap.dedent('''
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob, do_unlink=True)
    warnings = []
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    bpy.context.scene.collection.objects.link(cam)
    bpy.context.scene.camera = cam
    cam.location = (3, 3, 10)

    def image(name, alpha):
        img = bpy.data.images.new(name, 4, 4, alpha=True, float_buffer=True)
        px = np.ones((16, 4), np.float32) * 0.5
        px[:, 3] = alpha
        img.pixels.foreach_set(px.reshape(-1))
        img.update()
        return img

    def material(name):
        mat = bpy.data.materials.new(name)
        mat.use_nodes = True
        nodes = mat.node_tree.nodes
        return mat, nodes, mat.node_tree.links, nodes["Principled BSDF"]

    def plane(name, mat, location, scale=(1, 1, 1)):
        bpy.ops.mesh.primitive_plane_add(size=2, location=location)
        ob = bpy.context.active_object
        ob.name = name
        ob.scale = scale
        ob.data.materials.append(mat)
        return ob

    def masked(name, image_name, alpha, transparent_first):
        """A material: a Mix Shader of a Transparent BSDF (first or second) and the Principled
        BSDF, its factor an image's Alpha."""
        mat, nodes, links, bsdf = material(name)
        tex = nodes.new("ShaderNodeTexImage")
        tex.image = image(image_name, alpha)
        clear = nodes.new("ShaderNodeBsdfTransparent")
        mix = nodes.new("ShaderNodeMixShader")
        links.new(tex.outputs["Alpha"], mix.inputs["Fac"])
        shaders = (clear, bsdf) if transparent_first else (bsdf, clear)
        links.new(shaders[0].outputs[0], mix.inputs[1])
        links.new(shaders[1].outputs[0], mix.inputs[2])
        links.new(mix.outputs[0], nodes["Material Output"].inputs["Surface"])
        return mat

    def export_now():
        warnings.clear()
        dg = bpy.context.evaluated_depsgraph_get()
        return export.export_scene(dg, warnings.append)

    def row_of(sc, ob):
        """The material row of the triangles around object ob's location."""
        centre = sc["positions"].reshape(-1, 3, 3).mean(axis=1)
        near = np.hypot(centre[:, 0] - ob.location[0], centre[:, 1] - ob.location[1]) < 1.2
        return int(sc["tri_material"][near][0]), np.repeat(near, 3)
''')

SCRIPT = HELPERS + textwrap.dedent('''
    result = {"version": list(bpy.app.version)}
    plain, *_ = material("Plain")
    plane("Plain", plain, (0, 0, 0))
    sc = export_now()
    result["plain"] = {k: sc[k] is None for k in ("mat_detail", "tangents", "tex_alpha",
                                                  "tex_alpha_offset")}

    nm, nodes, links, bsdf = material("Mapped")
    tex = nodes.new("ShaderNodeTexImage")
    tex.image = image("nmap", 1.0)
    nmap = nodes.new("ShaderNodeNormalMap")
    nmap.inputs["Strength"].default_value = 0.7
    links.new(tex.outputs["Color"], nmap.inputs["Color"])
    links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])
    plane("Mapped", nm, (3, 0, 0))
    plane("Mirrored", nm, (6, 0, 0), scale=(-1, 1, 1))

    plane("Leaf", masked("Leaf", "mask", 0.25, transparent_first=True), (0, 3, 0))

    half, nodes, links, bsdf = material("Half")
    bsdf.inputs["Alpha"].default_value = 0.5
    clear = nodes.new("ShaderNodeBsdfTransparent")
    mix = nodes.new("ShaderNodeMixShader")
    mix.inputs["Fac"].default_value = 0.4  # the Transparent BSDF second: alpha x (1 - 0.4)
    links.new(bsdf.outputs[0], mix.inputs[1])
    links.new(clear.outputs[0], mix.inputs[2])
    links.new(mix.outputs[0], nodes["Material Output"].inputs["Surface"])
    plane("Half", half, (3, 3, 0))

    bumped, nodes, links, bsdf = material("Bumped")
    tex = nodes.new("ShaderNodeTexImage")
    tex.image = image("height", 1.0)
    bump = nodes.new("ShaderNodeBump")
    bump.invert = True
    bump.inputs["Distance"].default_value = 0.3
    links.new(tex.outputs["Color"], bump.inputs["Height"])
    links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    plane("Bumped", bumped, (6, 3, 0))

    odd, nodes, links, bsdf = material("Odd")
    noise = nodes.new("ShaderNodeTexNoise")  # a node the material program does not evaluate
    noise.name = "Noisy"
    nmap = nodes.new("ShaderNodeNormalMap")
    links.new(noise.outputs["Color"], nmap.inputs["Color"])
    links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])
    objspace, nodes, links, bsdf = material("ObjSpace")
    nmap = nodes.new("ShaderNodeNormalMap")
    nmap.space = "OBJECT"
    links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])
    plane("Odd", odd, (0, 6, 0))
    ob = plane("ObjSpace", objspace, (3, 6, 0), scale=(2, 2, 2))
    ob.rotation_euler = (0.0, 0.0, math.pi / 2)

    sc = export_now()
    cols = core.DETAIL_COLUMNS
    rows = {}
    table_rows = sc["mat_detail"].tolist()
    # Rows are in the order the materials were first met: read them back by the objects' corners.
    for ob in bpy.data.objects:
        if ob.type != "MESH":
            continue
        m, corners = row_of(sc, ob)
        rows[ob.name] = {"detail": dict(zip(cols, table_rows[m])),
                         "tangents": sc["tangents"][corners].tolist()}
    result["rows"] = rows
    result["tex_alpha_offset"] = sc["tex_alpha_offset"].tolist()
    result["tex_alpha"] = sc["tex_alpha"].tolist()
    result["warnings"] = list(warnings)
    with open(out, "w") as f:
        json.dump(result, f)
    sys.stdout.flush()
    os._exit(0)
''')


def test_detail_export(blender, tmp_path):
    r = json.loads(bh.run_script(blender, tmp_path, SCRIPT, "detail.json").read_text())
    v4 = tuple(r["version"]) >= (4, 0, 0)
    # No normal map, no alpha: no new arrays.
    assert r["plain"] == {"mat_detail": True, "tangents": True, "tex_alpha": True,
                          "tex_alpha_offset": True}
    rows = r["rows"]
    mapped = rows["Mapped"]["detail"]
    assert mapped["normal_space"] == 1 and mapped["normal_texture"] >= 0
    assert mapped["normal_strength"] == pytest.approx(0.7)
    assert mapped["strength_mix"] == (1.0 if v4 else 0.0)
    assert mapped["terminator"] == (2.0 if v4 else 1.0)
    t = rows["Mapped"]["tangents"]
    assert all(abs(sum(c * c for c in v[:3]) - 1.0) < 1e-4 and v[3] == 1.0 for v in t)
    assert all(v[0] == pytest.approx(1.0, abs=1e-4) for v in t)  # u runs along +x
    mirrored = rows["Mirrored"]["tangents"]
    assert all(v[0] == pytest.approx(-1.0, abs=1e-4) and v[3] == -1.0 for v in mirrored)
    assert all(v == [0.0, 0.0, 0.0, 0.0] for v in rows["Plain"]["tangents"])
    leaf = rows["Leaf"]["detail"]
    assert leaf["alpha"] == 1.0 and leaf["alpha_texture"] >= 0
    offset = r["tex_alpha_offset"][int(leaf["alpha_texture"])]
    assert r["tex_alpha"][offset:offset + 16] == [0.25] * 16
    assert rows["Half"]["detail"]["alpha"] == pytest.approx(0.5 * 0.6)
    bumped = rows["Bumped"]["detail"]
    assert bumped["normal_space"] == 4 and bumped["bump_distance"] == pytest.approx(-0.3)
    # Cycles' step: the node's Filter Width (4.x, 0.1 pixel by default), a whole pixel in 3.x.
    assert bumped["bump_step"] == pytest.approx(0.1 if v4 else 1.0)
    odd = rows["Odd"]["detail"]  # the Color's own value, the flat normal, with a warning
    assert (odd["normal_r"], odd["normal_g"], odd["normal_b"]) == (0.5, 0.5, 1.0)
    w = r["warnings"]
    assert any("'Odd'" in m and "Noisy" in m for m in w), w
    obj = rows["ObjSpace"]["detail"]  # the object's rotation (its scale divided out)
    assert obj["normal_space"] == 2
    turn = [obj[f"obj_{i}{j}"] for i in range(3) for j in range(3)]
    assert turn == pytest.approx([0, -1, 0, 1, 0, 0, 0, 0, 1], abs=1e-6)
    assert not any("Transparent" in m or "'Leaf'" in m for m in w), w


PROGRAM_SCRIPT = HELPERS + textwrap.dedent('''
    def principled_alpha(name, location, chain):
        """A material whose Principled Alpha is fed by chain(nodes, links) -> output socket."""
        mat, nodes, links, bsdf = material(name)
        links.new(chain(nodes, links), bsdf.inputs["Alpha"])
        return plane(name, mat, location)

    def texture(nodes, links, image_name, alpha, scale=None):
        """An Image Texture node of a 4 x 4 image of that alpha, its UVs scaled by a Mapping
        (scale: x and y) or read plain."""
        tex = nodes.new("ShaderNodeTexImage")
        tex.image = image(image_name, alpha)
        if scale is not None:
            coords = nodes.new("ShaderNodeTexCoord")
            mapping = nodes.new("ShaderNodeMapping")
            mapping.inputs["Scale"].default_value = (scale, scale, 1.0)
            links.new(coords.outputs["UV"], mapping.inputs["Vector"])
            links.new(mapping.outputs["Vector"], tex.inputs["Vector"])
        return tex

    def tiled_mask(nodes, links):
        return texture(nodes, links, "tiled mask", 0.25, scale=3.0).outputs["Alpha"]

    def ramped_mask(nodes, links):
        ramp = nodes.new("ShaderNodeValToRGB")
        links.new(texture(nodes, links, "ramp mask", 1.0).outputs["Color"], ramp.inputs["Fac"])
        return ramp.outputs["Color"]

    def straight_mask(nodes, links):
        return texture(nodes, links, "straight mask", 0.75).outputs["Alpha"]

    objects = {"Tiled": principled_alpha("Tiled", (0, 0, 0), tiled_mask),
               "Ramped": principled_alpha("Ramped", (3, 0, 0), ramped_mask),
               "Straight": principled_alpha("Straight", (6, 0, 0), straight_mask)}

    # The Transparent BSDF second: the surface's alpha is 1 - the factor.
    objects["Flipped"] = plane("Flipped", masked("Flipped", "flipped mask", 0.25,
                                                 transparent_first=False), (0, 3, 0))

    mapped, nodes, links, bsdf = material("MappedNormal")
    nmap = nodes.new("ShaderNodeNormalMap")
    links.new(texture(nodes, links, "tiled normal", 1.0, scale=2.0).outputs["Color"],
              nmap.inputs["Color"])
    links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])
    objects["MappedNormal"] = plane("MappedNormal", mapped, (3, 3, 0))

    mathbump, nodes, links, bsdf = material("MathBump")
    times = nodes.new("ShaderNodeMath")
    times.operation = "MULTIPLY"
    times.inputs[1].default_value = 2.0
    bump = nodes.new("ShaderNodeBump")
    links.new(texture(nodes, links, "height", 1.0).outputs["Color"], times.inputs[0])
    links.new(times.outputs[0], bump.inputs["Height"])
    links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    objects["MathBump"] = plane("MathBump", mathbump, (6, 3, 0))

    # A colour program that reads an Image Texture's Alpha (no surface alpha).
    mixed, nodes, links, bsdf = material("AlphaMix")
    mix = nodes.new("ShaderNodeMixRGB")
    mix.inputs["Color1"].default_value = (1, 0, 0, 1)
    mix.inputs["Color2"].default_value = (0, 0, 1, 1)
    links.new(texture(nodes, links, "colour mask", 0.5).outputs["Alpha"], mix.inputs["Fac"])
    links.new(mix.outputs["Color"], bsdf.inputs["Base Color"])
    objects["AlphaMix"] = plane("AlphaMix", mixed, (0, 6, 0))

    sc = export_now()
    result = {"version": list(bpy.app.version), "rows": {}, "warnings": list(warnings)}
    offsets = sc["tex_alpha_offset"]
    for name, ob in objects.items():
        m, corners = row_of(sc, ob)
        off = int(sc["mat_program"][m]) if sc["mat_program"] is not None else -1
        head = sc["program"][off:off + 6].tolist() if off >= 0 else None
        result["rows"][name] = {
            "detail": dict(zip(core.DETAIL_COLUMNS, sc["mat_detail"][m].tolist())),
            "program": head, "tangents": bool(np.abs(sc["tangents"][corners]).sum() > 0)}
    # The alpha planes' values (each image's alpha is one value throughout).
    result["planes"] = sorted(set(np.round(sc["tex_alpha"], 3).tolist()))
    result["n_planes"] = int((offsets >= 0).sum())
    # The exported scene renders (the core validates the new column values).
    render = core.render(sc, {"width": 16, "height": 16, "indirect": 0})
    result["finite"] = bool(np.isfinite(render["combined"]).all())
    with open(out, "w") as f:
        json.dump(result, f)
    sys.stdout.flush()
    os._exit(0)
''')


def test_node_chains_feed_the_program_outputs(blender, tmp_path):
    """Alpha, a Normal Map's Color and a Bump's Height driven by node chains the material
    program evaluates (a Mapping-tiled mask, a ColorRamp, a Transparent mix's complemented
    factor, a Mapping-tiled normal map, a Math node on a height) are compiled into the
    program's alpha and normal outputs (mat_detail's DETAIL_PROGRAM), without a colour output;
    an Image Texture linked straight in stays the direct path (a texture row, no program); a
    colour program reading a texture's Alpha gets its alpha plane; all without warnings."""
    r = json.loads(bh.run_script(blender, tmp_path, PROGRAM_SCRIPT, "chains.json").read_text())
    rows = r["rows"]
    for name in ("Tiled", "Ramped", "Flipped"):
        d, head = rows[name]["detail"], rows[name]["program"]
        assert d["alpha_texture"] == -2 and d["alpha"] == 1.0, name
        assert d["normal_space"] == 0, name
        assert head is not None and head[3] == -1 and head[4] >= 0 and head[5] == -1, name
    straight = rows["Straight"]
    assert straight["detail"]["alpha_texture"] >= 0 and straight["program"] is None
    normal = rows["MappedNormal"]
    assert normal["detail"]["normal_space"] == 1 and normal["detail"]["normal_texture"] == -2
    assert normal["program"][5] >= 0 and normal["program"][3] == -1 and normal["tangents"]
    bump = rows["MathBump"]
    assert bump["detail"]["normal_space"] == 4 and bump["detail"]["normal_texture"] == -2
    assert bump["program"][5] >= 0 and not bump["tangents"]
    colour = rows["AlphaMix"]
    assert colour["program"][3] >= 0 and colour["program"][4] == -1
    assert colour["detail"]["alpha_texture"] == -1
    # Alpha planes: the three masks the programs read (0.25 twice, 0.5 for the colour's) and
    # the straight one (0.75); the ramp's mask is read by its colour only.
    assert r["planes"] == [0.25, 0.5, 0.75] and r["n_planes"] == 4
    assert r["finite"]
    assert r["warnings"] == [], r["warnings"]
