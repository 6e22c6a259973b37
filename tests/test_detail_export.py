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

SCRIPT = bh.ADDON_SCRIPT_HEAD + textwrap.dedent('''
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

    def export_now():
        warnings.clear()
        dg = bpy.context.evaluated_depsgraph_get()
        return export.export_scene(dg, warnings.append)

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

    leaf, nodes, links, bsdf = material("Leaf")
    tex = nodes.new("ShaderNodeTexImage")
    tex.image = image("mask", 0.25)
    clear = nodes.new("ShaderNodeBsdfTransparent")
    mix = nodes.new("ShaderNodeMixShader")
    links.new(tex.outputs["Alpha"], mix.inputs["Fac"])
    links.new(clear.outputs[0], mix.inputs[1])
    links.new(bsdf.outputs[0], mix.inputs[2])
    links.new(mix.outputs[0], nodes["Material Output"].inputs["Surface"])
    plane("Leaf", leaf, (0, 3, 0))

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
    checker = nodes.new("ShaderNodeTexChecker")
    nmap = nodes.new("ShaderNodeNormalMap")
    nmap.name = "Checker Map"
    links.new(checker.outputs["Color"], nmap.inputs["Color"])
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
    tri_material = sc["tri_material"]
    positions = sc["positions"]
    for ob in bpy.data.objects:
        if ob.type != "MESH":
            continue
        x, y = ob.location[0], ob.location[1]
        centre = positions.reshape(-1, 3, 3).mean(axis=1)
        near = np.hypot(centre[:, 0] - x, centre[:, 1] - y) < 1.2
        m = int(tri_material[near][0])
        corners = np.repeat(near, 3)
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
    assert any("'Odd'" in m and "Checker" in m for m in w), w
    obj = rows["ObjSpace"]["detail"]  # the object's rotation (its scale divided out)
    assert obj["normal_space"] == 2
    turn = [obj[f"obj_{i}{j}"] for i in range(3) for j in range(3)]
    assert turn == pytest.approx([0, -1, 0, 1, 0, 0, 0, 0, 1], abs=1e-6)
    assert not any("Transparent" in m or "'Leaf'" in m for m in w), w
