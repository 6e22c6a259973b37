"""The materials' diffuse lobes as the add-on exports them (addon/rsm_render/export.py) in both
Blenders: the Principled BSDF's is Burley's with its Roughness in Blender 3.x and Lambert's in
4.x; the Diffuse BSDF's is Lambert's; a mix of lobes takes the one of the most albedo, with a
warning; the roughness is clamped to [0, 1] as Cycles clamps it; the specular lobes carry
each version's inputs."""

import json
import textwrap

import pytest

import blender_harness as bh

pytestmark = pytest.mark.blender

SCRIPT = bh.ADDON_SCRIPT_HEAD + textwrap.dedent('''
    warnings = []

    def material(name, kind, roughness=0.5):
        mat = bpy.data.materials.new(name)
        mat.use_nodes = True
        nodes = mat.node_tree.nodes
        nodes.clear()
        bsdf = nodes.new(kind)
        bsdf.inputs["Roughness"].default_value = roughness
        out = nodes.new("ShaderNodeOutputMaterial")
        mat.node_tree.links.new(bsdf.outputs[0], out.inputs["Surface"])
        return mat, bsdf

    table = export.MaterialTable(warnings.append)
    rows = {}
    mat, _ = material("Principled", "ShaderNodeBsdfPrincipled", 0.3)
    rows["principled"] = table.material_id(mat)
    mat, bsdf = material("Rough", "ShaderNodeBsdfPrincipled", 0.3)
    value = mat.node_tree.nodes.new("ShaderNodeValue")  # a Value node is not held to [0, 1]
    value.outputs[0].default_value = 1.7
    mat.node_tree.links.new(value.outputs[0], bsdf.inputs["Roughness"])
    rows["clamped"] = table.material_id(mat)
    mat, _ = material("Diffuse", "ShaderNodeBsdfDiffuse", 0.0)
    rows["diffuse"] = table.material_id(mat)
    # Mostly Principled, some Diffuse.
    mat, principled = material("Mix", "ShaderNodeBsdfPrincipled", 0.6)
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    diffuse = nodes.new("ShaderNodeBsdfDiffuse")
    mix = nodes.new("ShaderNodeMixShader")
    mix.inputs["Fac"].default_value = 0.2
    links.new(principled.outputs[0], mix.inputs[1])
    links.new(diffuse.outputs[0], mix.inputs[2])
    links.new(mix.outputs[0], nodes["Material Output"].inputs["Surface"])
    rows["mix"] = table.material_id(mat)
    mat, glossy = material("Glossy", "ShaderNodeBsdfGlossy", 0.4)
    glossy.inputs["Color"].default_value = (0.9, 0.5, 0.1, 1.0)
    rows["glossy"] = table.material_id(mat)
    bsdf_rows = table.bsdf().tolist()
    with open(out, "w") as f:
        json.dump({"rows": {k: bsdf_rows[v] for k, v in rows.items()},
                   "version": list(bpy.app.version), "warnings": warnings}, f)
    sys.stdout.flush()
    os._exit(0)
''')

COLUMNS = ("model", "roughness", "spec_model", "spec_weight", "metallic", "specular", "ior",
           "tint_r", "tint_g", "tint_b", "multiscatter")  # csrc/rsm.h's RSM_BSDF_COLUMNS
LAMBERT, BURLEY = 0.0, 1.0


def _row(values):
    return dict(zip(COLUMNS, values))


def test_material_lobes(blender, tmp_path):
    """Each version's Principled and Glossy BSDF, with its node defaults: 3.x's Specular 0.5,
    Specular Tint 0 and GGX; 4.x's Specular IOR Level 0.5, IOR 1.5, white tint and
    Multiscatter GGX."""
    r = json.loads(bh.run_script(blender, tmp_path, SCRIPT, "lobes.json").read_text())
    rows = {k: _row(v) for k, v in r["rows"].items()}
    assert rows["diffuse"] == _row([LAMBERT, 0.0, 0, 1.0, 0.0, 0.5, 1.5, 1.0, 1.0, 1.0, 0])
    mixed = [w for w in r["warnings"] if "mixes diffuse lobes" in w]
    glossy_warned = [w for w in r["warnings"] if "not its reflections of other surfaces" in w]
    assert len(glossy_warned) == 1 and "'Glossy'" in glossy_warned[0], r["warnings"]
    v4 = tuple(r["version"]) >= (4, 0, 0)
    # Each version's diffuse lobe, Principled and Glossy models and node defaults.
    model, principled, glossy, ms = ((LAMBERT, 2, 4, 1) if v4 else (BURLEY, 1, 3, 0))
    tint = 1.0 if v4 else 0.0
    spec = dict(spec_model=principled, spec_weight=1.0, metallic=0.0, specular=0.5,
                ior=1.5 if v4 else 1.45, tint_r=tint, tint_g=tint, tint_b=tint, multiscatter=ms)
    assert rows["principled"] == pytest.approx(dict(model=model, roughness=0.3, **spec))
    assert rows["clamped"] == pytest.approx(dict(model=model, roughness=1.0, **spec))
    assert rows["mix"] == pytest.approx(dict(model=model, roughness=0.6,
                                             **dict(spec, spec_weight=0.8)))
    assert (rows["glossy"]["spec_model"], rows["glossy"]["multiscatter"]) == (glossy, ms)
    # 4.x's lobes are all Lambert's: a mix of them is no mix of lobes.
    assert len(mixed) == (0 if v4 else 1) and all("'Mix'" in w for w in mixed), r["warnings"]
    g = rows["glossy"]
    assert (g["model"], g["roughness"], g["spec_weight"]) == (LAMBERT, pytest.approx(0.4), 1.0)
    assert (g["tint_r"], g["tint_g"], g["tint_b"]) == pytest.approx((0.9, 0.5, 0.1))
