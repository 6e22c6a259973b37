"""Mesh export (addon/rsm_render/export.py) against Blender's own per-element API.

The export reads meshes in bulk (foreach_get of generic attributes in 4.x, uint32 indices, the
vertices and face corners transformed before they are spread to triangle corners). This test
builds a mesh of every kind of face (triangles, quads, a concave quad, a hexagon) sharing
vertices, with face
material indices (one beyond the last slot, which Blender clamps) and custom split normals,
places it twice (two instances, one mirrored), and compares what export_scene gives with
what a plain Python loop over mesh.loop_triangles and the objects' matrices says, in both
Blenders.
"""

import textwrap

import numpy as np
import pytest

import blender_harness as bh

pytestmark = pytest.mark.blender

SCRIPT = bh.ADDON_SCRIPT_HEAD + textwrap.dedent('''
    from mathutils import Matrix
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob)

    # A grid of 3 x 4 vertices that the faces share (so that vertex and corner indices differ).
    verts = [(0, 0, 0), (1, 0, 0.1), (2, 0, 0), (3, 0, 0.2),
             (0, 1, 0), (1, 1, 0), (2, 1, 0.1), (3, 1, 0),
             (0, 2, 0), (1, 2, 0.2), (2, 2, 0), (2.4, 1.4, 0)]
    faces = [(0, 1, 5, 4),            # quad, not planar
             (1, 2, 5), (2, 6, 5),    # triangles
             (2, 3, 7, 6),            # quad
             (4, 5, 6, 10, 9, 8),     # hexagon
             (6, 7, 11, 10)]          # concave quad (reflex at vertex 11)
    mesh = bpy.data.meshes.new("faces")
    mesh.from_pydata(verts, [], faces)
    mesh.polygons.foreach_set("material_index", [0, 1, 5, 1, 0, 1])  # 5: clamped to the last slot
    mesh.uv_layers.new(name="UVMap")
    mesh.uv_layers["UVMap"].data.foreach_set(
        "uv", [c for i in range(len(mesh.loops)) for c in (0.1 * i, 1.0 - 0.05 * i)])
    mesh.polygons.foreach_set("use_smooth", [True] * len(faces))
    if bpy.app.version < (4, 1, 0):
        mesh.use_auto_smooth = True
    split = [(0.0, 0.3 * (i % 3), 1.0) for i in range(len(mesh.loops))]
    mesh.normals_split_custom_set(split)
    mesh.update()
    colours = [(0.8, 0.1, 0.1), (0.1, 0.8, 0.1)]
    for name, colour in zip(("red", "green"), colours):
        material = bpy.data.materials.new(name)
        material.diffuse_color = colour + (1.0,)
        mesh.materials.append(material)
    a = bpy.data.objects.new("A", mesh)
    b = bpy.data.objects.new("B", mesh)
    a.matrix_world = Matrix.Translation((0.5, -1.0, 2.0)) @ Matrix.Rotation(0.3, 4, "X")
    b.matrix_world = Matrix.Translation((0.0, 3.0, 0.0)) @ Matrix.Diagonal((-1.0, 2.0, 0.5, 1.0))
    for ob in (a, b):
        bpy.context.scene.collection.objects.link(ob)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    camera.location = (3.0, 1.0, 10.0)
    bpy.context.scene.collection.objects.link(camera)
    bpy.context.scene.camera = camera
    depsgraph = bpy.context.evaluated_depsgraph_get()
    exported = export.export_scene(depsgraph, lambda m: None)

    # The same, element by element.
    ref_p, ref_n, ref_slot = [], [], []
    for ob in (a, b):
        me = ob.evaluated_get(depsgraph).data
        me.calc_loop_triangles()
        if bpy.app.version < (4, 1, 0):
            me.calc_normals_split()
        m = ob.matrix_world
        normal_matrix = m.to_3x3().inverted_safe().transposed()
        corner_normal = (lambda l: me.corner_normals[l].vector) if bpy.app.version >= (4, 1, 0) \\
            else (lambda l: me.loops[l].normal)
        for tri in me.loop_triangles:
            ref_slot.append(min(me.polygons[tri.polygon_index].material_index,
                                len(me.materials) - 1))
            for v, l in zip(tri.vertices, tri.loops):
                ref_p.append(tuple(m @ me.vertices[v].co))
                n = normal_matrix @ corner_normal(l)
                ref_n.append(tuple(n.normalized()))
    np.savez(out, positions=exported["positions"], normals=exported["normals"],
             tri_material=exported["tri_material"], albedo=exported["mat_albedo"],
             ref_positions=np.array(ref_p), ref_normals=np.array(ref_n),
             ref_slot=np.array(ref_slot),
             colours=np.array(colours))
    sys.stdout.flush(); os._exit(0)
''')


def test_mesh_export_matches_blender_per_element(blender, tmp_path):
    d = np.load(bh.run_script(blender, tmp_path, SCRIPT, "export.npz"))
    # 2 + 1 + 1 + 2 + 4 + 2 triangles per copy.
    assert d["positions"].shape == d["ref_positions"].shape == (2 * 12 * 3, 3)
    # float64 transforms, then float32: within float32 rounding of coordinates up to ~7.
    np.testing.assert_allclose(d["positions"], d["ref_positions"], atol=2e-6)
    np.testing.assert_allclose(d["normals"], d["ref_normals"], atol=1e-5)
    # Each triangle's material row has the albedo of its face's (clamped) slot.
    albedo = d["albedo"][d["tri_material"]]
    np.testing.assert_allclose(albedo, d["colours"][d["ref_slot"]], atol=1e-6)
    assert set(d["ref_slot"].tolist()) == {0, 1}
