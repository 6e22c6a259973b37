"""Blender scene -> the core's scene dict (see core.py). The only module that reads scene data.

export_scene() walks the evaluated depsgraph once: meshes (modifiers, instances and instanced
collections included) become one flat array of per-corner vertices in world space, material
slots a global material table, light objects rows of the lights array. Bulk data is read with
foreach_get into numpy; there is no Python loop per vertex or triangle.
"""

import contextlib
import copy
import math
from typing import NamedTuple

import bpy
import mathutils
import numpy as np

from . import core, props, shader_program, surface_detail


class ExportError(Exception):
    """A scene the core cannot render; the message is for the user."""


# Object types that evaluate to a mesh (CURVES, POINTCLOUD and VOLUME do not).
MESH_TYPES = frozenset({'MESH', 'CURVE', 'SURFACE', 'FONT', 'META'})

GREY_ALBEDO = (0.8, 0.8, 0.8)
BLACK = (0.0, 0.0, 0.0)

# Rec. 709 luma, Blender's default scene-linear colour -> value conversion.
_LUMA = np.array([0.2126, 0.7152, 0.0722])

_FLOAT32_MAX = float(np.finfo(np.float32).max)

# Blender API changes this module follows.
_HAS_CORNER_NORMALS = bpy.app.version >= (4, 1, 0)   # mesh.corner_normals replaces split normals
# From 4.0 a mesh's positions, face material indices and UV maps are generic attributes, and
# mesh.loop_triangle_polygons gives each triangle's face: foreach_get copies them in one block,
# many times faster than through vertices.co, loop_triangles' material_index and uv_layers
# (the times are in the commit that made the switch, baead2c).
_MESH_ATTRIBUTES = bpy.app.version >= (4, 0, 0)
_PRINCIPLED_EMISSION = 'Emission Color' if bpy.app.version >= (4, 0, 0) else 'Emission'
_PRINCIPLED_TRANSMISSION = ('Transmission Weight' if bpy.app.version >= (4, 0, 0)
                            else 'Transmission')
# The Principled BSDF's diffuse: Burley's "Disney" diffuse, with its roughness-dependent
# retro-reflection, before 4.0; Lambert's (under the specular layer) from 4.0 on.
_PRINCIPLED_BURLEY = bpy.app.version < (4, 0, 0)
LAMBERT_LOBE = (core.DIFFUSE_LAMBERT, 0.0)
# The specular lobes of the Principled and Glossy BSDFs, as each version's Cycles has them.
_SPEC_PRINCIPLED = core.SPEC_PRINCIPLED_4 if bpy.app.version >= (4, 0, 0) else core.SPEC_PRINCIPLED_3
_SPEC_GLOSSY = core.SPEC_GLOSSY_4 if bpy.app.version >= (4, 0, 0) else core.SPEC_GLOSSY_3
_PRINCIPLED_SPECULAR = 'Specular IOR Level' if bpy.app.version >= (4, 0, 0) else 'Specular'
# Lobes the core does not render, by their weight input: (socket, what it is).
_PRINCIPLED_UNRENDERED = (('Coat Weight', 'coat'), ('Sheen Weight', 'sheen'),
                          ('Subsurface Weight', 'subsurface'), ('Anisotropic', 'anisotropy'))
if bpy.app.version < (4, 0, 0):
    _PRINCIPLED_UNRENDERED = (('Clearcoat', 'clearcoat'), ('Sheen', 'sheen'),
                              ('Subsurface', 'subsurface'), ('Anisotropic', 'anisotropy'))
_SPOT_COS = bpy.app.version < (4, 0, 0)  # Cycles' spot intensity had a cos factor before 4.0
# An area light of power P has radiance P/(4A) in Cycles 3.x (the core's unit) and P/(pi A) in
# 4.x, as measured in both Cycles (tests/test_cycles_direct.py compares the area light).
_AREA_POWER_TO_CORE = 4.0 / math.pi if bpy.app.version >= (4, 0, 0) else 1.0


def export_scene(depsgraph, warn, camera=None, test_break=None):
    """The core's scene dict for an evaluated depsgraph.

    warn: callable(message) for things rendered differently from Cycles (the render goes on).
    camera: camera object to render from (RenderEngine.camera_override); default scene.camera.
    test_break: optional callable() -> bool checked between objects; True raises core.Cancelled.
    Raises ExportError for a scene that cannot be rendered at all.
    """
    scene = depsgraph.scene_eval  # animated and driven values as this render evaluated them
    camera_dict = export_camera(camera if camera is not None else scene.camera, depsgraph)
    materials = MaterialTable(warn)
    geometry = _GeometryBuilder(materials, warn)
    lights, light_names = [], []
    for count, instance in enumerate(depsgraph.object_instances):
        if test_break is not None and count % 256 == 0 and test_break():
            raise core.Cancelled("export cancelled")
        ob = instance.object
        # show_self is False for an instancer whose own geometry is hidden by its instances.
        if ob.hide_render or not instance.show_self:
            continue
        if ob.type == 'LIGHT':
            row = light_row(ob, np.array(instance.matrix_world, dtype=np.float64), warn)
            if row is not None:
                lights.append(row)
                light_names.append(ob.name)
        elif ob.type in MESH_TYPES:
            flags = object_flags(ob, warn)
            if _holdout_in_view_layer(instance, depsgraph):
                flags |= core.MAT_HOLDOUT
            geometry.add(ob, instance.matrix_world, flags)
    positions, normals, tri_material, uvs, colors = geometry.finish()
    mat_albedo, mat_emission = materials.arrays()
    tex_alpha_offset, tex_alpha = materials.alpha_planes.arrays(len(materials.textures.rows()))
    return {
        **geometry.program_inputs(),
        **materials.program_arrays(),
        "positions": positions,
        "normals": normals,
        "triangles": np.arange(len(positions), dtype=np.uint32).reshape(-1, 3),
        "tri_material": tri_material,
        "mat_albedo": mat_albedo,
        "mat_emission": mat_emission,
        "mat_texture": np.array(materials.texture, dtype=np.int32),
        "mat_flags": np.array(materials.flags, dtype=np.int32),
        "mat_bsdf": materials.bsdf(),
        "uvs": uvs,
        "colors": colors,
        "textures": materials.textures.rows(),
        "tex_pixels": materials.textures.pixels(),
        # Surface detail (surface_detail.py): None, no arrays, for a scene without any.
        "mat_detail": surface_detail.detail_arrays(materials.detail),
        "tangents": geometry.tangents,
        "tex_alpha_offset": tex_alpha_offset,
        "tex_alpha": tex_alpha,
        "light_names": light_names,  # for the render report; the core ignores it
        "lights": (np.stack(lights) if lights
                   else np.zeros((0, len(core.LIGHT_COLUMNS)), dtype=np.float32)),
        "camera": camera_dict,
        **world_radiance(scene.world, warn),
    }


# ---------------------------------------------------------------------------------------------
# Geometry

def object_flags(ob, warn):
    """The core's RSM_MAT_* bits an object adds to its materials: holdout (Object > Visibility >
    Holdout) and camera ray visibility (Object > Visibility > Ray Visibility > Camera)."""
    flags = 0
    if getattr(ob, "is_holdout", False):
        flags |= core.MAT_HOLDOUT
    if not getattr(ob, "visible_camera", True):
        flags |= core.MAT_CAMERA_HIDDEN
    if not getattr(ob, "visible_shadow", True):
        warn(f"Object '{ob.name}': shadow ray visibility off is not supported; it casts shadows")
    return flags


def _holdout_in_view_layer(instance, depsgraph):
    """Whether the view layer makes an object a holdout (its collection's Holdout checkbox), as
    Cycles asks it: of the instancer for an instance, else of the object itself."""
    owner = instance.parent if instance.is_instance and instance.parent is not None \
        else instance.object
    holdout_get = getattr(owner.original, "holdout_get", None)
    if holdout_get is None:
        return False
    try:
        return bool(holdout_get(view_layer=depsgraph.view_layer))
    except (RuntimeError, TypeError):  # not in this view layer
        return False


def _attribute_array(mesh, name, field, width, count, dtype=np.float32):
    """Attribute `name` as a flat array of count * width values, or None where the mesh has no
    such attribute of that size."""
    attribute = mesh.attributes.get(name)
    if attribute is None or len(attribute.data) != count:
        return None
    out = np.empty(count * width, dtype=dtype)
    try:
        attribute.data.foreach_get(field, out)
    except (TypeError, AttributeError, RuntimeError):  # another type than the one asked for
        return None
    return out


def _read_uvs(mesh, tri_loops):
    """(3T, 2) float32 UVs of the active render UV map per triangle corner, or None."""
    layer = next((layer for layer in mesh.uv_layers if layer.active_render), None)
    if layer is None:
        return None
    return _read_uv_layer(mesh, layer, tri_loops)


def _read_uv_layer(mesh, layer, tri_loops):
    uv = _attribute_array(mesh, layer.name, "vector", 2, len(mesh.loops)) if _MESH_ATTRIBUTES \
        else None
    if uv is None:
        uv = np.empty(len(mesh.loops) * 2, dtype=np.float32)
        layer.data.foreach_get("uv", uv)
    return uv.reshape(-1, 2)[tri_loops]


def _texture_space(mesh):
    """The mesh's texture space (location, size) for Generated coordinates, with Blender's 1
    for a flat side."""
    location = np.array(getattr(mesh, "texspace_location", (0.0, 0.0, 0.0)), dtype=np.float64)
    size = np.array(getattr(mesh, "texspace_size", (1.0, 1.0, 1.0)), dtype=np.float64)
    return location, np.where(size != 0.0, size, 1.0)


@contextlib.contextmanager
def _mesh_data(ob):
    """ob's mesh datablock: its own data for a mesh, else a conversion freed afterwards (the
    same triangulation read_mesh made of it)."""
    if ob.type == 'MESH':
        yield ob.data
        return
    data = ob.to_mesh()
    try:
        yield data
    finally:
        ob.to_mesh_clear()


def _read_colors(mesh, tri_vertices, tri_loops):
    """{attribute name: (3T, 3) float32 linear colours per triangle corner} of every colour
    attribute, with '' for the active render one (what a Color Attribute node with no name
    reads)."""
    attributes = getattr(mesh, "color_attributes", None)
    if attributes is None or len(attributes) == 0:
        return {}
    out = {}
    for attribute in attributes:
        domain_size = len(mesh.vertices) if attribute.domain == 'POINT' else len(mesh.loops)
        rgba = np.empty(domain_size * 4, dtype=np.float32)
        attribute.data.foreach_get("color", rgba)
        index = tri_vertices if attribute.domain == 'POINT' else tri_loops
        out[attribute.name] = rgba.reshape(-1, 4)[index, :3]
    render_index = getattr(attributes, "render_color_index", 0)
    if 0 <= render_index < len(attributes):
        out[""] = out[attributes[render_index].name]
    return out


def read_mesh(mesh):
    """Triangles of a mesh in object space.

    Returns (co (V, 3) float32 vertex positions, tri_vertices (3T,) and tri_loops (3T,) uint32:
    each triangle corner's vertex and face corner, corner_normals (L, 3) float32,
    material_index (T,) int32, uvs (3T, 2) float32 or None, colors {name: (3T, 3) float32},
    its texture space (_texture_space)) or
    None for a mesh without faces. Normals are Blender's corner normals, which already are the
    face normal on flat faces and honour sharp edges, auto smooth and custom normals. UVs are
    the active render UV map's; colours every colour attribute's (see _read_colors). Indices are
    read as uint32, the type Blender stores them in, which foreach_get copies in one block
    (as int32 it converts each one: the times are in commit baead2c).
    """
    mesh.calc_loop_triangles()
    n_tris = len(mesh.loop_triangles)
    if n_tris == 0:
        return None
    n_vertices = len(mesh.vertices)
    co = _attribute_array(mesh, "position", "vector", 3, n_vertices) if _MESH_ATTRIBUTES else None
    if co is None:
        co = np.empty(n_vertices * 3, dtype=np.float32)
        mesh.vertices.foreach_get("co", co)
    tri_vertices = np.empty(n_tris * 3, dtype=np.uint32)
    mesh.loop_triangles.foreach_get("vertices", tri_vertices)
    tri_loops = np.empty(n_tris * 3, dtype=np.uint32)
    mesh.loop_triangles.foreach_get("loops", tri_loops)
    if _MESH_ATTRIBUTES:
        tri_faces = np.empty(n_tris, dtype=np.int32)
        mesh.loop_triangle_polygons.foreach_get("value", tri_faces)
        # No 'material_index' attribute: every face uses the first slot.
        face_material = _attribute_array(mesh, "material_index", "value", 1, len(mesh.polygons),
                                         np.int32)
        material_index = (face_material[tri_faces] if face_material is not None
                          else np.zeros(n_tris, dtype=np.int32))
    else:
        material_index = np.empty(n_tris, dtype=np.int32)
        mesh.loop_triangles.foreach_get("material_index", material_index)
    corner_normals = np.empty(len(mesh.loops) * 3, dtype=np.float32)
    if _HAS_CORNER_NORMALS:
        mesh.corner_normals.foreach_get("vector", corner_normals)
    else:
        mesh.calc_normals_split()
        mesh.loops.foreach_get("normal", corner_normals)
    uvs = _read_uvs(mesh, tri_loops)
    return (co.reshape(-1, 3), tri_vertices, tri_loops, corner_normals.reshape(-1, 3),
            material_index, uvs, _read_colors(mesh, tri_vertices, tri_loops),
            _texture_space(mesh))


def _apply_linear(matrices, vectors):
    """(K, 3, 3) matrices applied to (V, 3) vectors -> (K, V, 3) float64. One matrix (an object
    without instances, the usual case) is one 2-D product in float64: numpy's stacked product of
    float32 vectors with a float64 matrix gives the same numbers several times slower."""
    vectors = vectors.astype(np.float64, copy=False)
    if len(matrices) == 1:
        return (vectors @ matrices[0].T)[None]
    return vectors @ matrices.transpose(0, 2, 1)


def transform_points(matrices, points):
    """(K, 4, 4) affine matrices applied to (V, 3) points -> (K, V, 3) float64."""
    world = _apply_linear(matrices[:, :3, :3], points)
    world += matrices[:, None, :3, 3]
    return world


def _cross(a, b):
    """np.cross of (K, 3) rows: the same products and differences, without np.cross's own work
    per call (three calls per object), which costs more than its arithmetic here."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=-1)


def transform_normals(matrices, normals):
    """(K, 4, 4) matrices applied to (V, 3) normals -> (K, V, 3) unit normals, float64.

    Normals transform by the inverse transpose of the linear part. Its multiple, the cofactor
    matrix (columns c1 x c2, c2 x c0, c0 x c1 of the columns c of the linear part), exists for
    singular matrices too (an object scaled flat keeps the normal of its plane); the sign of the
    determinant keeps normals of mirrored (negatively scaled) objects pointing out. Normals that
    come out zero or non-finite are set to zero, which tells the core to use the face normal.
    """
    c0, c1, c2 = (matrices[:, :3, i] for i in range(3))
    cofactor = np.stack([_cross(c1, c2), _cross(c2, c0), _cross(c0, c1)], axis=-1)
    det = np.einsum('ki,ki->k', c0, cofactor[:, :, 0])
    cofactor *= np.where(det < 0.0, -1.0, 1.0)[:, None, None]
    n = _apply_linear(cofactor, normals)
    length = np.sqrt(np.einsum('kvi,kvi->kv', n, n))
    good = np.isfinite(length) & (length > 0.0)
    if good.all():  # the usual case: no mask to apply
        n /= length[..., None]
        return n
    n /= np.where(good, length, 1.0)[..., None]
    n[~good] = 0.0
    return n


class _Mesh(NamedTuple):
    """One evaluated mesh's triangles as read_mesh gives them, and the material slots they use."""
    co: np.ndarray
    tri_vertices: np.ndarray
    tri_loops: np.ndarray
    corner_normals: np.ndarray
    material_index: np.ndarray
    used_slots: np.ndarray
    uvs: object
    colors: dict
    texspace: tuple  # (texture space location, size), for Generated coordinates


class _GeometryBuilder:
    """Collects mesh instances, then writes them into one set of preallocated arrays.

    Triangulation is cached per evaluated mesh, so instanced copies share it, and instances
    of one mesh with the same materials are transformed together in one batch.
    """

    def __init__(self, materials, warn):
        self.materials = materials
        self.warn = warn
        self.meshes = {}   # key -> (positions, normals, material_index, used slots) or None
        self.groups = {}   # (mesh key, material ids, object name) -> list of 4x4 matrices
        self._program_arrays = {}  # the programs' per-corner inputs, made by finish()
        self.corner_tangents = {}  # (mesh key, UV map name) -> (3T, 4) object-space tangents
        self.corner_uvs = {}  # (mesh key, UV map name) -> (3T, 2) UVs a program reads, or None
        self.tangents = None  # (V, 4) world tangents, when a material has a tangent-space map

    def _mesh_key(self, ob):
        # An evaluated mesh is its own datablock per distinct geometry (modifiers make a new
        # one), so its address identifies the triangulation. Other types are converted from
        # the object, so the object's original and its data together identify the result.
        if ob.type == 'MESH':
            return ('MESH', ob.data.as_pointer())
        return (ob.type, ob.original.as_pointer(), ob.data.as_pointer() if ob.data else 0)

    def _triangulate(self, ob):
        if ob.type == 'MESH':
            mesh_data = read_mesh(ob.data)
        else:
            try:
                mesh = ob.to_mesh()
            except RuntimeError as error:
                self.warn(f"Object '{ob.name}' could not be converted to a mesh ({error}); "
                          "it is not rendered")
                return None
            try:
                mesh_data = read_mesh(mesh) if mesh is not None else None
            finally:
                ob.to_mesh_clear()
        if mesh_data is None:
            return None
        co, tri_vertices, tri_loops, corner_normals, material_index, uvs, colors, texspace = \
            mesh_data
        return _Mesh(co, tri_vertices, tri_loops, corner_normals, material_index,
                     np.unique(material_index), uvs, colors, texspace)

    def add(self, ob, matrix_world, flags=0):
        key = self._mesh_key(ob)
        if key not in self.meshes:
            self.meshes[key] = self._triangulate(ob)
        mesh = self.meshes[key]
        if mesh is None:
            return
        material_ids = self.materials.slot_ids(ob, mesh.used_slots, flags, matrix_world)
        group = self.groups.setdefault((key, material_ids, ob.name), [])
        group.append(np.array(matrix_world, dtype=np.float64))
        self._read_tangents(ob, key, mesh, material_ids)
        self._read_program_uvs(ob, key, mesh, material_ids)

    def _read_tangents(self, ob, key, mesh, material_ids):
        """The tangents of each UV map a tangent-space normal map of ob's materials names
        (once per mesh and map; only meshes with such a material do this work)."""
        for row in set(material_ids):
            detail = self.materials.detail[row]
            if detail is None or detail.tangent_uv is None or \
                    (key, detail.tangent_uv) in self.corner_tangents:
                continue
            with _mesh_data(ob) as data:
                self.corner_tangents[(key, detail.tangent_uv)] = surface_detail.mesh_tangents(
                    data, detail.tangent_uv, mesh.tri_loops, mesh.corner_normals, mesh.co,
                    mesh.tri_vertices, mesh.uvs, f"Object '{ob.name}'", self.warn)

    def _read_program_uvs(self, ob, key, mesh, material_ids):
        """The UV maps that the programs of ob's materials name, besides the active render one
        (mesh.uvs): once per mesh and map (None where the mesh has none of that name), and
        only for meshes with such a material."""
        names = {uv_name for row in set(material_ids) if self.materials.program[row] is not None
                 for uv_name in self.materials.program[row].uv_maps
                 if uv_name and (key, uv_name) not in self.corner_uvs}
        if not names:
            return
        with _mesh_data(ob) as data:
            for uv_name in names:
                layer = data.uv_layers.get(uv_name)
                self.corner_uvs[(key, uv_name)] = (
                    None if layer is None else mesh.uvs
                    if layer.active_render and mesh.uvs is not None
                    else _read_uv_layer(data, layer, mesh.tri_loops))

    def _corner_attributes(self, key, material_ids, name, slot):
        """(3T, 2) UVs and (3T, 3) colours of one mesh for the materials of its slots: the UVs
        where a material has a texture, the colour attribute each material reads."""
        mesh = self.meshes[key]
        uvs, colors = mesh.uvs, mesh.colors
        n = 3 * len(mesh.material_index)
        corner_uvs, corner_colors = np.zeros((n, 2), np.float32), np.ones((n, 3), np.float32)
        for row in np.unique(np.asarray(material_ids)[slot]):
            corners = np.repeat(np.asarray(material_ids)[slot] == row, 3)
            if self.materials.texture[row] >= 0 or self.materials.reads_uv(row):
                if uvs is None:
                    self.warn(f"Object '{name}' has a texture but no UV map; the texture is read "
                              "at UV (0, 0)")
                else:
                    corner_uvs[corners] = uvs[corners]
            attribute = self.materials.vertex_color[row]
            if attribute is not None:
                if attribute in colors:
                    corner_colors[corners] = colors[attribute]
                else:
                    # Cycles reads a missing attribute as black.
                    self.warn(f"Object '{name}' has no colour attribute "
                              f"'{attribute or '(active render)'}'; it reads black")
                    corner_colors[corners] = 0.0
        return corner_uvs, corner_colors

    def _write_tangents(self, key, material_ids, slot, matrices, start, end):
        """World tangents of one group's corners whose material has a tangent-space map."""
        n = len(slot) * 3
        corner = np.zeros((n, 4), np.float32)
        for row in set(material_ids):
            detail = self.materials.detail[row]
            if detail is None or detail.tangent_uv is None:
                continue
            corners = np.repeat(np.asarray(material_ids)[slot] == row, 3)
            corner[corners] = self.corner_tangents[(key, detail.tangent_uv)][corners]
        self.tangents[start:end] = surface_detail.transform_tangents(matrices, corner).reshape(-1, 4)

    def finish(self):
        """-> positions (V, 3), normals (V, 3) float32, tri_material (V/3,) int32, uvs (V, 2)
        and colors (V, 3) float32 (None when no material uses them)."""
        n_corners = sum(len(self.meshes[key].tri_vertices) * len(matrices)
                        for (key, _, _), matrices in self.groups.items())
        positions = np.empty((n_corners, 3), dtype=np.float32)
        normals = np.empty((n_corners, 3), dtype=np.float32)
        tri_material = np.empty(n_corners // 3, dtype=np.int32)
        want_uvs = any(t >= 0 for t in self.materials.texture) or \
            any(self.materials.reads_uv(row) for row in range(len(self.materials.texture)))
        want_tangents = any(d is not None and d.tangent_uv is not None
                            for d in self.materials.detail)
        self.tangents = np.zeros((n_corners, 4), dtype=np.float32) if want_tangents else None
        want_colors = any(c is not None for c in self.materials.vertex_color)
        uvs = np.zeros((n_corners, 2), dtype=np.float32) if want_uvs else None
        colors = np.ones((n_corners, 3), dtype=np.float32) if want_colors else None
        start = 0
        for (key, material_ids, name), matrices in self.groups.items():
            mesh = self.meshes[key]
            material_index = mesh.material_index
            matrices = np.stack(matrices)
            n_tris = len(material_index)
            end = start + len(matrices) * 3 * n_tris
            # Vertices and face corners are transformed (fewer than the triangle corners: a
            # grid has half as many vertices as triangles), rounded to float32, then spread to
            # the corners (the same numbers as rounding the corners: half the bytes to move).
            world = transform_points(matrices, mesh.co)
            # NaN/inf from the mesh or the matrix, or beyond float32: refuse the render and say
            # where, rather than draw a scene that is not the one the user made. The vertices
            # are tested first; only where one fails are the triangles' corners (a vertex no
            # triangle uses does not count).
            if not (np.abs(world) <= _FLOAT32_MAX).all():
                finite = np.abs(world[:, mesh.tri_vertices]) <= _FLOAT32_MAX
                if not finite.all():
                    n_bad = int(np.count_nonzero(~finite.reshape(-1, 9).all(-1)))
                    raise ExportError(f"Object '{name}' has {n_bad} triangles with non-finite "
                                      "vertex positions (NaN or infinite); fix the mesh or its "
                                      "transform")
            with np.errstate(over="ignore", invalid="ignore"):  # only unused vertices overflow
                world = world.astype(np.float32)
            k = len(matrices)
            np.take(world, mesh.tri_vertices, axis=1,
                    out=positions[start:end].reshape(k, -1, 3))
            np.take(transform_normals(matrices, mesh.corner_normals).astype(np.float32),
                    mesh.tri_loops, axis=1, out=normals[start:end].reshape(k, -1, 3))
            # Blender clamps a face's material index to the last slot.
            slot = np.clip(material_index, 0, len(material_ids) - 1)
            tri_material[start // 3:end // 3] = np.tile(np.asarray(material_ids)[slot],
                                                        len(matrices))
            if want_tangents:
                self._write_tangents(key, material_ids, slot, matrices, start, end)
            if want_uvs or want_colors:
                corner_uvs, corner_colors = self._corner_attributes(key, material_ids, name, slot)
                if want_uvs:
                    uvs[start:end] = np.tile(corner_uvs, (len(matrices), 1))
                if want_colors:
                    colors[start:end] = np.clip(np.tile(corner_colors, (len(matrices), 1)),
                                                0.0, 1.0)
            start = end
        self._program_arrays = self._program_inputs(n_corners)
        if uvs is not None and not np.isfinite(uvs).all():
            self.warn("Some UV coordinates are not finite (NaN or infinite); they read UV (0, 0)")
            uvs[~np.isfinite(uvs)] = 0.0
        if colors is not None and not np.isfinite(colors).all():
            self.warn("Some colour attribute values are not finite (NaN or infinite); they read "
                      "black")
            colors[~np.isfinite(colors)] = 0.0
        return positions, normals, tri_material, uvs, colors

    def _program_inputs(self, n_corners):
        """The per-corner inputs material programs read, in the groups' order (as finish()
        writes the corners): {"prog_uvs": (K, V, 2), "prog_generated", "prog_object": (V, 3)},
        each only when some program reads it (a scene without programs gets none)."""
        names = self.materials.uv_names
        programs = [p for p in self.materials.program if p is not None]
        out = {}
        if not programs:
            return out
        generated = any(p.uses_generated for p in programs)
        obj = any(p.uses_object for p in programs)
        prog_uvs = np.zeros((len(names), n_corners, 2), np.float32) if names else None
        gen = np.zeros((n_corners, 3), np.float32) if generated else None
        obc = np.zeros((n_corners, 3), np.float32) if obj else None
        start = 0
        for (key, material_ids, name), matrices in self.groups.items():
            mesh = self.meshes[key]
            n = len(mesh.tri_vertices)
            end = start + len(matrices) * n
            location, size = mesh.texspace
            for uv_name, k in names.items():
                uvs = mesh.uvs if uv_name == '' else self.corner_uvs.get((key, uv_name))
                if uvs is not None:
                    prog_uvs[k, start:end] = np.tile(uvs, (len(matrices), 1))
                elif any(self.materials.program[row] is not None
                         and uv_name in self.materials.program[row].uv_maps
                         for row in material_ids):
                    self.warn(f"Object '{name}' has no UV map "
                              f"'{uv_name or '(active render)'}'; it reads UV (0, 0)")
            co = mesh.co[mesh.tri_vertices].astype(np.float64)
            if obc is not None:
                obc[start:end] = np.tile(co, (len(matrices), 1))
            if gen is not None:
                # Blender's Generated coordinates: the texture space (auto: the bounds) to
                # [0, 1] on each axis.
                gen[start:end] = np.tile((co - location) / (2.0 * size) + 0.5, (len(matrices), 1))
            start = end
        for key, array, what in (("prog_uvs", prog_uvs, "UV"), ("prog_generated", gen, "Generated"),
                                 ("prog_object", obc, "Object")):
            if array is not None:
                if not np.isfinite(array).all():
                    self.warn(f"Some {what} texture coordinates are not finite (NaN or infinite); "
                              "they read 0")
                    array[~np.isfinite(array)] = 0.0
                out[key] = array
        return out

    def program_inputs(self):
        """What _program_inputs made in finish() ({} before, or without programs)."""
        return self._program_arrays


# ---------------------------------------------------------------------------------------------
# Materials

class TextureTable:
    """The images that materials read: one texture row per (image, extension, interpolation),
    their texels converted once per image to linear RGB."""

    def __init__(self, warn):
        self.warn = warn
        self.index = {}    # (image address, extension, interpolation) -> row
        self.texels = {}   # image address -> (offset, width, height)
        self._rows, self._pixels, self._count = [], [], 0

    def texture_id(self, image, extension, interpolation, owner):
        """Row of the texture table for an Image Texture node's image and settings."""
        key = (image.as_pointer(), extension, interpolation)
        if key in self.index:
            return self.index[key]
        if image.as_pointer() not in self.texels:
            self.texels[image.as_pointer()] = self._add_image(image, owner)
        offset, width, height, srgb = self.texels[image.as_pointer()]
        self.index[key] = len(self._rows)
        self._rows.append(core.texture_row(offset, width, height, _EXTENSIONS.get(extension, 0),
                                           _INTERPOLATIONS.get(interpolation, 0), srgb))
        if extension not in _EXTENSIONS:
            self.warn(f"{owner}: image extension {extension} is not supported; it repeats")
        if interpolation not in _INTERPOLATIONS:
            self.warn(f"{owner}: image interpolation {interpolation} is not supported; it is "
                      "linear")
        return self.index[key]

    def _add_image(self, image, owner):
        width, height = (int(v) for v in image.size)
        pixels = None
        if width > 0 and height > 0:
            flat = np.empty(width * height * image.channels, dtype=np.float32)
            image.pixels.foreach_get(flat)
            pixels = flat.reshape(height * width, image.channels)
        if pixels is None or image.channels < 3:
            if pixels is not None:  # grey (and grey + alpha) images
                pixels = np.repeat(pixels[:, :1], 3, axis=1)
            else:
                # What Cycles shows for an image it cannot load: magenta.
                self.warn(f"{owner}: image '{image.name}' has no pixels (missing file?); "
                          "rendered magenta")
                pixels, width, height = np.array([[1.0, 0.0, 1.0]], np.float32), 1, 1
        rgb = np.ascontiguousarray(pixels[:, :3], dtype=np.float64)
        space = image.colorspace_settings.name
        # 8-bit sRGB images hold display values, which the core blends and then decodes, as
        # Cycles does; float images are already scene linear.
        srgb = not image.is_float and space == 'sRGB'
        linear = image.is_float or space in _LINEAR_SPACES or space.startswith('Linear')
        if not (srgb or linear):
            self.warn(f"{owner}: image '{image.name}' in colour space '{space}' is read as "
                      "linear")
        if not np.isfinite(rgb).all():
            self.warn(f"{owner}: image '{image.name}' has non-finite texels; they read black")
            rgb[~np.isfinite(rgb)] = 0.0
        offset = self._count
        self._pixels.append(np.clip(rgb, 0.0, 1.0).astype(np.float32))
        self._count += width * height
        return offset, width, height, srgb

    def rows(self):
        return (np.stack(self._rows) if self._rows
                else np.zeros((0, len(core.TEXTURE_COLUMNS)), dtype=np.int32))

    def pixels(self):
        return (np.concatenate(self._pixels) if self._pixels
                else np.zeros((0, 3), dtype=np.float32))


_EXTENSIONS = {'REPEAT': core.TEX_REPEAT, 'EXTEND': core.TEX_EXTEND, 'CLIP': core.TEX_CLIP}
_INTERPOLATIONS = {'Linear': core.TEX_LINEAR, 'Closest': core.TEX_CLOSEST,
                   'Cubic': core.TEX_LINEAR, 'Smart': core.TEX_LINEAR}
_LINEAR_SPACES = frozenset({'Non-Color', 'Raw', 'Linear', 'Linear Rec.709', 'scene_linear'})


class MaterialTable:
    """Global material table: one row per distinct Blender material and object flags (plus the
    grey fallback)."""

    def __init__(self, warn):
        self.warn = warn
        self.albedo = []
        self.emission = []
        self.texture = []       # per row: texture table row or -1
        self.vertex_color = []  # per row: colour attribute name ('' the active render) or None
        self.flags = []         # per row: core.MAT_* bits
        self.lobe = []          # per row: (core.DIFFUSE_* model, roughness)
        self.spec = []          # per row: Specular (or None)
        self.detail = []        # per row: surface_detail.Detail (or None)
        self.alpha_planes = surface_detail.AlphaPlanes()
        self.index = {}   # (material address (None: the grey fallback), object flags) -> row
        self.closures = {}  # material address -> its closure, read once
        self.textures = TextureTable(warn)
        self.program = []       # per row: its shader_program.Program or None
        self.uv_names = {}      # UV map name ('' the active render one) -> prog_uvs index

    def _row(self, key, closure, flags):
        self.index[key] = len(self.albedo)
        self.albedo.append(closure.albedo)
        self.emission.append(closure.emission)
        self.texture.append(closure.texture)
        self.lobe.append(closure.lobe)
        self.spec.append(closure.spec)
        program = closure.program
        self.program.append(program)
        # A program reads its colour attribute itself; the flag is today's direct path (also
        # for a program of the alpha or normal only, which reads the same attribute if any:
        # _ShaderReader gives its compiler the direct path's).
        program_color = program is not None and program.has_color
        self.vertex_color.append(program.attribute if program is not None
                                 and program.attribute is not None else closure.vertex_color)
        direct_color = not program_color and closure.vertex_color is not None
        self.detail.append(closure.detail)
        self.flags.append(flags | (core.MAT_VERTEX_COLOR if direct_color else 0)
                          | (core.MAT_HOLDOUT if closure.holdout else 0))
        return self.index[key]

    def material_id(self, material, flags=0, matrix=None):
        """Row of a material with object flags; matrix: the object's 4 x 4 world matrix, which
        a material with an Object-space normal map gets a row of its own for."""
        if material is None:
            if (None, flags) not in self.index:
                self._row((None, flags), Closure(GREY_ALBEDO, BLACK), flags)
            return self.index[(None, flags)]
        if material.as_pointer() not in self.closures:
            self.closures[material.as_pointer()] = material_closure(
                material, self.warn, self.textures, self.uv_index, self.alpha_planes)
        closure = self.closures[material.as_pointer()]
        key = (material.as_pointer(), flags)
        # An Object-space normal map: a row per object transform (surface_detail.object_detail).
        detail = surface_detail.object_detail(closure.detail, matrix)
        if detail is not closure.detail:
            key += (detail.row.tobytes(),)
            closure = copy.copy(closure)
            closure.detail = detail
        if key not in self.index:
            self._row(key, closure, flags)
        return self.index[key]

    def slot_ids(self, ob, used_slots, flags=0, matrix=None):
        """Material row per material slot of ob, as a tuple; only used slots are resolved.
        matrix: the instance's world matrix (for Object-space normal maps)."""
        slots = ob.material_slots
        if len(slots) == 0:
            self.warn(f"Object '{ob.name}' has no material; rendered grey diffuse")
            return (self.material_id(None, flags),)
        ids = [0] * len(slots)
        for slot in np.unique(np.clip(used_slots, 0, len(slots) - 1)):
            material = slots[int(slot)].material
            if material is None:
                self.warn(f"Object '{ob.name}': material slot {int(slot) + 1} is empty; "
                          "rendered grey diffuse")
            ids[int(slot)] = self.material_id(material, flags, matrix)
        return tuple(ids)

    def uv_index(self, name):
        """The prog_uvs index of UV map `name` ('' the active render one), added on first use."""
        return self.uv_names.setdefault(name, len(self.uv_names))

    def program_arrays(self):
        """-> {"mat_program": (M,) int32 offsets (-1 none), "program": int32 words} of the
        rows' programs, or {} when no row has one (the core then runs none)."""
        if all(p is None for p in self.program):
            return {}
        offsets, words, at = [], [], 0
        for program in self.program:
            if program is None:
                offsets.append(-1)
                continue
            offsets.append(at)
            words.append(program.words)
            at += len(program.words)
        return {"mat_program": np.array(offsets, dtype=np.int32),
                "program": np.concatenate(words).astype(np.int32)}

    def reads_uv(self, row):
        """Whether row's surface detail reads a texture (at the UVs)."""
        return self.detail[row] is not None and self.detail[row].reads_uv

    def arrays(self):
        """-> mat_albedo (M, 3) in [0, 1], mat_emission (M, 3) >= 0, float32."""
        albedo = np.array(self.albedo, dtype=np.float32).reshape(-1, 3)
        emission = np.array(self.emission, dtype=np.float32).reshape(-1, 3)
        return np.clip(albedo, 0.0, 1.0), np.maximum(emission, 0.0)

    def bsdf(self):
        """-> mat_bsdf (M, len(core.BSDF_COLUMNS)) float32: each row's diffuse lobe and
        specular lobe, clamped to the ranges Cycles clamps them to (roughness, metallic,
        specular, tint to [0, 1], the IOR to [1, 100])."""
        rows = []
        for (model, roughness), spec in zip(self.lobe, self.spec):
            if spec is None:
                rows.append(core.bsdf_row(model, _unit(roughness)))
                continue
            rows.append(core.bsdf_row(
                model, _unit(spec.roughness if model == core.DIFFUSE_LAMBERT else roughness),
                spec.model, _unit(spec.weight), _unit(spec.metallic), _unit(spec.specular),
                min(max(spec.ior, 1.0), 100.0), tuple(_unit(t) for t in spec.tint),
                spec.multiscatter))
        return np.array(rows, dtype=np.float32).reshape(-1, len(core.BSDF_COLUMNS))


def _unit(value):
    return min(max(float(value), 0.0), 1.0)


class Specular(NamedTuple):
    """A material's specular lobe: core.SPEC_* model, its share of the material (a Mix
    shader's factor), and its inputs (csrc/rsm.h's RSM_BSDF_COLUMNS)."""
    model: int
    weight: float
    roughness: float
    metallic: float = 0.0
    specular: float = 0.5
    ior: float = 1.5
    tint: tuple = (1.0, 1.0, 1.0)
    multiscatter: bool = False


class Closure:
    """What RSM renders of a material: albedo (x texture x vertex colour), emission, holdout,
    the diffuse lobe (core.DIFFUSE_* model, roughness) and the specular one (Specular or
    None)."""

    def __init__(self, albedo, emission, texture=-1, vertex_color=None, holdout=False,
                 lobe=LAMBERT_LOBE, spec=None, program=None, detail=None):
        self.albedo, self.emission = tuple(albedo), tuple(emission)
        self.texture, self.vertex_color, self.holdout = texture, vertex_color, holdout
        self.lobe, self.spec = lobe, spec
        self.program = program  # a shader_program.Program: the albedo's colour, or None
        self.detail = detail  # surface_detail.Detail: its normal and alpha, or None


def material_closure(material, warn, textures=None, uv_index=None, alpha_planes=None):
    """The Closure of a Blender material as RSM renders it.

    Read from the node tree as Cycles sees it (the active output for target ALL or CYCLES);
    a material without nodes is a diffuse surface of its viewport colour, as in Cycles.
    textures: the TextureTable that Image Texture nodes are added to (None: textures are read
    as their node's socket value, with a warning).
    uv_index: MaterialTable.uv_index, which numbers the UV maps a material program reads
    (None, or no textures: no program; a node chain gives its input's own value, with a
    warning). alpha_planes: the AlphaPlanes the textures' alpha goes to (None: no surface
    detail is read).
    """
    reader = None
    if not material.use_nodes or material.node_tree is None:
        albedo, emission = np.array(material.diffuse_color[:3], dtype=np.float64), np.zeros(3)
    else:
        output = material.node_tree.get_output_node('CYCLES')
        if output is None:
            warn(f"Material '{material.name}' has no Material Output node for Cycles; "
                 "rendered grey diffuse")
            return Closure(GREY_ALBEDO, BLACK)
        reader = _ShaderReader(f"Material '{material.name}'", warn, world=False,
                               textures=textures, uv_index=uv_index, alpha_planes=alpha_planes)
        albedo, emission = reader.closure(output.inputs['Surface'])
    if not (np.isfinite(albedo).all() and np.isfinite(emission).all()):
        warn(f"Material '{material.name}' has a non-finite (NaN or infinite) colour or "
             "strength; rendered grey diffuse")
        return Closure(GREY_ALBEDO, BLACK)
    if reader is None:
        return Closure(albedo, emission)
    detail = None
    if textures is not None and alpha_planes is not None:
        detail = surface_detail.read_detail(output.inputs['Surface'], reader, alpha_planes, warn)
    return Closure(albedo, emission, reader.texture, reader.vertex_color, reader.holdout,
                   reader.lobe(), reader.specular(), reader.program(), detail)


def world_radiance(world, warn):
    """The scene dict's "background" (what the camera sees where there is no geometry) and
    "world" (the radiance that lights the surfaces, shadowed by the scene, into Diffuse
    Direct): both the world's Background shader, each turned off by the world's ray
    visibility in Cycles (World > Settings > Ray Visibility: Camera, Diffuse). A Background
    whose colour is an Environment Texture (equirectangular, optionally through a Mapping
    node's rotation) or a Nishita or Preetham Sky Texture (world_sky) gives "world_map" and
    "world_map_rotation", and the two become the map's multipliers (the Strength)."""
    environment = world_environment(world, warn)
    if environment is None:
        environment = world_sky(world, warn)
    if environment is not None:
        strength, pixels, rotation = environment
        radiance = (strength,) * 3
    else:
        radiance = world_background(world, warn)
    visibility = getattr(world, "cycles_visibility", None) if world is not None else None
    seen = bool(getattr(visibility, "camera", True))
    lights = bool(getattr(visibility, "diffuse", True))
    out = {"background": radiance if seen else BLACK, "world": radiance if lights else BLACK}
    if environment is not None:
        out.update(world_map=pixels, world_map_rotation=rotation)
    return out


def _linked_node(socket):
    """The node feeding an input socket (reroutes and muted nodes are not followed), or None."""
    if not socket.is_linked:
        return None, None
    link = socket.links[0]
    return link.from_node, link.from_socket


def _background_texture(world, kind):
    """(Background node, texture node) of a world whose output is a Background shader whose
    Color is the Color output of a node of type `kind`, else (None, None)."""
    if world is None or not world.use_nodes or world.node_tree is None:
        return None, None
    output = world.node_tree.get_output_node('CYCLES')
    if output is None:
        return None, None
    background, _ = _linked_node(output.inputs['Surface'])
    if background is None or background.bl_idname != 'ShaderNodeBackground' or background.mute:
        return None, None
    node, socket = _linked_node(background.inputs['Color'])
    if node is None or node.bl_idname != kind or socket.name != 'Color' or node.mute:
        return None, None
    return background, node


def _background_strength(background, label, warn):
    """The Background's Strength (its own value; a node driving it is not evaluated)."""
    if background.inputs['Strength'].is_linked:
        warn(f"{label}: the Strength input is driven by a node; its own value is used")
    return float(background.inputs['Strength'].default_value)


def world_environment(world, warn):
    """(strength, pixels (H, W, 3) linear float32, rotation (3, 3)) of a world whose output is a
    Background shader lit by an equirectangular Environment Texture, or None for any other
    world (read as a constant colour by world_background)."""
    background, env = _background_texture(world, 'ShaderNodeTexEnvironment')
    if env is None:
        return None
    label = f"World '{world.name}': environment texture '{env.name}'"
    if env.image is None:
        return None  # Cycles shows magenta; world_background warns about the unread input
    if env.projection != 'EQUIRECTANGULAR':
        warn(f"{label}: {env.projection.lower()} projection is not supported; it is read as "
             "equirectangular")
    strength = _background_strength(background, label, warn)
    rotation = _environment_rotation(env, label, warn)
    image = env.image
    width, height = (int(v) for v in image.size)
    if width <= 0 or height <= 0 or image.channels < 3:
        warn(f"{label}: image '{image.name}' has no RGB pixels (missing file?); the world is "
             "black")
        return 0.0, np.zeros((1, 1, 3), np.float32), rotation
    flat = np.empty(width * height * image.channels, dtype=np.float32)
    image.pixels.foreach_get(flat)
    rgb = flat.reshape(height, width, image.channels)[..., :3].astype(np.float64)
    space = image.colorspace_settings.name
    if not image.is_float and space == 'sRGB':  # 8-bit display values: decode to linear
        rgb = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    elif not (image.is_float or space in _LINEAR_SPACES or space.startswith('Linear')):
        warn(f"{label}: image '{image.name}' in colour space '{space}' is read as linear")
    if not (np.isfinite(rgb).all() and math.isfinite(strength)):
        warn(f"{label}: non-finite texels or strength; they read black")
        rgb[~np.isfinite(rgb)] = 0.0
        strength = strength if math.isfinite(strength) else 0.0
    return max(strength, 0.0), np.maximum(rgb, 0.0).astype(np.float32), rotation


# The Sky Texture's map: 1024 x 512 texels (0.35 degrees each), chosen by measurement on
# tests/blender/sky_scenes.py's scenes (README, "Sky Texture"): larger maps light the scene no
# better and the sky is smooth enough for the camera at this size; only the sun disc, when in
# view, is the map's texels rather than Cycles' sharp disc.
SKY_MAP_SIZE = (1024, 512)


def world_sky(world, warn):
    """(strength, pixels (H, W, 3) linear float32, rotation (3, 3)) of a world whose output is a
    Background shader lit by a Sky Texture: the Nishita sky (with its sun disc) or the
    Preetham sky, computed by the core as Cycles shows it (csrc/rsm_sky.c); None for any other
    world. The Hosek-Wilkie sky is not read (world_background warns and uses the Background's
    own colour): its model is tables of fitted coefficients, not a formula."""
    background, sky = _background_texture(world, 'ShaderNodeTexSky')
    if sky is None:
        return None
    label = f"World '{world.name}': sky texture '{sky.name}'"
    if sky.sky_type not in ('NISHITA', 'PREETHAM'):
        warn(f"{label}: the {sky.sky_type.replace('_', '-').title()} sky is not supported "
             "(Nishita and Preetham are); the Background's own colour is used instead")
        return None
    strength = _background_strength(background, label, warn)
    rotation = _environment_rotation(sky, label, warn)
    _sky_texture_mapping_unread(sky, label, warn)
    if sky.sky_type == 'NISHITA':
        params = {name: float(getattr(sky, name)) for name in core.SKY_PARAMETERS}
    else:
        params = {"sun_direction": tuple(float(c) for c in sky.sun_direction),
                  "turbidity": float(sky.turbidity)}
    values = [v for p in params.values() for v in (p if isinstance(p, tuple) else (p,))]
    # Blender stores a NaN or infinite Strength as the largest float; the core takes a world
    # up to 1e20 (csrc/rsm_validate.c).
    if not all(math.isfinite(v) for v in values) or not abs(strength) <= 1e20:
        warn(f"{label}: a non-finite (NaN or infinite) setting, or a strength beyond 1e20; "
             "the world is black")
        return 0.0, np.zeros((1, 1, 3), np.float32), rotation
    key = (sky.sky_type, tuple(sorted(params.items())), SKY_MAP_SIZE)
    pixels = _SKY_CACHE.get(key)
    if pixels is None:
        width, height = SKY_MAP_SIZE
        try:
            if sky.sky_type == 'NISHITA':
                pixels, _ = core.sky_map(params, width, height)
            else:
                pixels = core.sky_preetham_map(params["sun_direction"], params["turbidity"],
                                               width, height)
        except ValueError as error:
            warn(f"{label}: {error}; the world is black")
            return 0.0, np.zeros((1, 1, 3), np.float32), rotation
        pixels.flags.writeable = False  # shared by the renders that reuse it
        _SKY_CACHE.clear()
        _SKY_CACHE[key] = pixels
    return max(strength, 0.0), pixels, rotation


# The last sky computed, by its settings: the viewport and an animation whose sky does not
# change render again without computing it again (a tenth to a third of a second).
_SKY_CACHE = {}


def _sky_texture_mapping_unread(sky, label, warn):
    """Warn when a Sky Texture's own texture mapping (the node's Properties > Texture Mapping,
    identity by default) would move the sky: it is not read."""
    mapping = sky.texture_mapping
    if not (np.allclose(mapping.scale[:], 1.0) and np.allclose(mapping.rotation[:], 0.0)
            and np.allclose(mapping.translation[:], 0.0)):
        warn(f"{label}: its own texture mapping (node properties) is not supported; the sky is "
             "read unmoved by it")


def _environment_rotation(env, label, warn):
    """The lookup rotation of an Environment or Sky Texture's Vector input: identity, or the
    rotation of a Mapping node (its location and scale are not read) fed by nothing or by the
    Generated coordinates. A Vector input the node has turned off (a Nishita sky with its sun
    disc has none: Blender hides it, and Cycles reads the view direction) is identity."""
    vector = next((s for s in env.inputs if s.identifier == 'Vector'
                   and getattr(s, 'enabled', True)), None)
    mapping, _ = (None, None) if vector is None else _linked_node(vector)
    if mapping is None:
        return np.eye(3)
    if mapping.bl_idname != 'ShaderNodeMapping':
        warn(f"{label}: its Vector input, driven by '{mapping.name}', is not evaluated; the "
             "map is not turned")
        return np.eye(3)
    source, socket = _linked_node(mapping.inputs['Vector'])
    if source is not None and not (source.bl_idname == 'ShaderNodeTexCoord'
                                   and socket.name == 'Generated'):
        warn(f"{label}: the Mapping node's Vector input, driven by '{source.name}', is read as "
             "the view direction")
    inputs = mapping.inputs
    if any(inputs[name].is_linked for name in ('Rotation', 'Scale', 'Location')
           if name in inputs):
        warn(f"{label}: the Mapping node's inputs driven by nodes use their own values")
    if 'Scale' in inputs and not np.allclose(inputs['Scale'].default_value[:], 1.0):
        warn(f"{label}: the Mapping node's scale is not supported; only its rotation turns the "
             "map")
    if mapping.vector_type in ('POINT', 'TEXTURE') and \
            not np.allclose(inputs['Location'].default_value[:], 0.0):
        warn(f"{label}: the Mapping node's location is not supported; only its rotation turns "
             "the map")
    euler = mathutils.Euler(tuple(inputs['Rotation'].default_value), 'XYZ')
    r = np.array(euler.to_matrix(), dtype=np.float64)
    # Texture mapping moves the texture, not the vector: the inverse rotation.
    return r.T if mapping.vector_type == 'TEXTURE' else r


def world_background(world, warn):
    """Radiance the camera sees where there is no geometry: the world's Background shader."""
    if world is None:
        return BLACK
    if not world.use_nodes or world.node_tree is None:
        emission = np.array(world.color[:3], dtype=np.float64)
    else:
        output = world.node_tree.get_output_node('CYCLES')
        if output is None:
            warn(f"World '{world.name}' has no World Output node for Cycles; background is "
                 "black")
            return BLACK
        _, emission = _ShaderReader(f"World '{world.name}'", warn, world=True).closure(
            output.inputs['Surface'])
    if not np.isfinite(emission).all():
        warn(f"World '{world.name}' has a non-finite (NaN or infinite) colour or strength; "
             "background is black")
        return BLACK
    return tuple(float(c) for c in np.maximum(emission, 0.0))


class _ShaderReader:
    """Evaluates the shader node graph that feeds a Surface socket into (albedo, emission).

    The closures RSM renders (diffuse and emission) combine linearly, so Add and Mix shaders are
    exact; reroutes, muted nodes and node groups are followed. A base colour driven by a node
    chain is compiled into the material's program (shader_program.py); other inputs driven by
    anything other than an RGB or Value node use the socket's own value, with a warning.
    """

    def __init__(self, owner, warn, world, textures=None, uv_index=None, alpha_planes=None):
        self.owner = owner
        self.warn = warn
        self.world = world
        self.textures = textures
        # The material program that node chains into the base colour (and, surface_detail.py,
        # the alpha and the normal's input) compile into (None: no programs, e.g. for the
        # world); program_color: whether its colour output is taken.
        self.compiler = None
        if textures is not None and uv_index is not None:
            self.compiler = shader_program.Compiler(owner, warn, textures, uv_index, self._source,
                                                    alpha_planes)
        self.program_color = False
        # What the albedo is multiplied by: a texture row, a colour attribute ('' the active
        # render one); one of each per material. holdout: a Holdout shader was reached.
        self.texture = -1
        self.vertex_color = None
        self.holdout = False
        self.n_closures = 0
        # The diffuse lobes reached: [(albedo luminance x the mixes' weights on the way, lobe)].
        self.lobes = []
        self.specs = []  # the specular lobes reached: [Specular], its weight the mixes' share
        # An unknown shader: grey diffuse on a surface, nothing in the world.
        self.fallback = (np.zeros(3), np.zeros(3)) if world else (np.array(GREY_ALBEDO),
                                                                   np.zeros(3))

    @staticmethod
    def _source(socket, groups):
        """Follow the link into an input socket to the output socket that computes it.

        Returns (output socket, group stack) or (None, unlinked input socket whose own value
        applies). groups is the stack of group nodes entered, innermost last.
        """
        while True:
            links = [link for link in socket.links
                     if link.is_valid and not getattr(link, "is_muted", False)]
            if not links:
                return None, socket
            output = links[0].from_socket
            node = output.node
            if node.type == 'REROUTE':
                socket = node.inputs[0]
            elif node.mute:
                through = [link.from_socket for link in node.internal_links
                           if link.to_socket == output]
                if not through:
                    return None, output
                socket = through[0]
            elif node.type == 'GROUP':
                tree = node.node_tree
                outputs = [] if tree is None else [n for n in tree.nodes
                                                   if n.type == 'GROUP_OUTPUT']
                # The active Group Output counts, as in Blender; else the first one.
                group_output = next((n for n in outputs if n.is_active_output),
                                    outputs[0] if outputs else None)
                inner = None if group_output is None else next(
                    (s for s in group_output.inputs if s.identifier == output.identifier), None)
                if inner is None:
                    return None, output
                socket, groups = inner, groups + (node,)
            elif node.type == 'GROUP_INPUT':
                if not groups:
                    return None, output
                outer = next((s for s in groups[-1].inputs if s.identifier == output.identifier),
                             None)
                if outer is None:
                    return None, output
                socket, groups = outer, groups[:-1]
            else:
                return output, groups

    def _value(self, socket, groups, node, quiet=False):
        """An input's value as a float or an RGB array, following constant nodes.

        An input driven by a node RSM does not evaluate gives its own value and a warning, or
        None when quiet.
        """
        output, source = self._source(socket, groups)
        if output is not None:
            source = output
            if output.node.type not in {'RGB', 'VALUE'}:
                if quiet:
                    return None
                self.warn(f"{self.owner}: input '{socket.name}' of '{node.name}' is driven by "
                          f"'{output.node.name}', which RSM does not evaluate; "
                          "using the input's own value")
                source = socket
        value = source.default_value
        try:
            return np.array(value[:3], dtype=np.float64)
        except TypeError:  # a scalar socket
            return float(value)

    def _albedo(self, node, name, groups):
        """A base colour input: an RGB multiplier, recording an Image Texture or a colour
        attribute that drives it (the returned constant is then 1)."""
        output, _ = self._source(node.inputs[name], groups)
        source = None if output is None else output.node
        kind = None if source is None else source.bl_idname
        if kind == 'ShaderNodeTexImage' and output.name == 'Color' and source.image is None:
            self.warn(f"{self.owner}: image texture '{source.name}' has no image; rendered "
                      "magenta, as Cycles")
            return np.array([1.0, 0.0, 1.0])
        if (kind == 'ShaderNodeTexImage' and output.name == 'Color' and self.textures is not None
                and (self.compiler is None or self._plain_uv(source, groups))):
            texture = self._image_texture(source, groups)
            if texture is not None:
                if (self.texture >= 0 and self.texture != texture) or self.program_color:
                    self.warn(f"{self.owner}: more than one image texture feeds the colour; RSM "
                              f"uses the first, '{source.name}' gives its input's own value")
                    return self._color(node, name, groups, quiet_link=True)
                self.texture = texture
                return np.ones(3)
        if ((kind == 'ShaderNodeVertexColor' and output.name == 'Color') or
                (kind == 'ShaderNodeAttribute' and output.name == 'Color'
                 and source.attribute_type == 'GEOMETRY')):
            attribute = source.layer_name if kind == 'ShaderNodeVertexColor' else \
                source.attribute_name
            if (self.vertex_color is not None and self.vertex_color != attribute) or \
                    self.program_color:
                self.warn(f"{self.owner}: more than one colour attribute feeds the colour; RSM "
                          f"uses the first, '{source.name}' gives its input's own value")
                return self._color(node, name, groups, quiet_link=True)
            self.vertex_color = attribute
            if self.compiler is not None:  # a program of the alpha or normal reads the same one
                self.compiler.attribute = attribute
            return np.ones(3)
        if self.compiler is not None and source is not None and source.type not in {'RGB', 'VALUE'}:
            return self._program_color(node, name, groups)
        return self._color(node, name, groups)

    def _plain_uv(self, tex, groups):
        """Whether an Image Texture reads the active render UV map as it is (today's direct
        texture path; anything else on its Vector goes through the material program)."""
        vector, _ = self._source(tex.inputs['Vector'], groups)
        if vector is None:
            return True
        node = vector.node
        return ((node.bl_idname == 'ShaderNodeUVMap' and not node.uv_map) or
                (node.bl_idname == 'ShaderNodeTexCoord' and vector.name == 'UV'))

    def _program_color(self, node, name, groups):
        """A base colour input driven by a node chain: compiled into the material's program
        (whose colour then multiplies the returned 1), or its folded constant."""
        if self.program_color or self.texture >= 0 or self.vertex_color is not None:
            self.warn(f"{self.owner}: more than one varying colour feeds the material's colour; "
                      f"RSM uses the first, '{node.name}' gives its input's own value")
            return self._color(node, name, groups, quiet_link=True)
        value = self.compiler.set_output('color', node.inputs[name], groups)
        if value is not None:  # constant throughout: folded
            value = np.asarray(value, dtype=np.float64)
            return value if value.shape == (3,) else np.full(3, float(value))
        self.program_color = True
        return np.ones(3)

    def program(self):
        """The material's compiled program (shader_program.Program: its colour, alpha and
        normal outputs, whichever vary), or None."""
        return self.compiler.program() if self.compiler is not None else None

    def _image_texture(self, tex, groups):
        """Texture table row of an Image Texture node, or None (its socket value applies)."""
        label = shader_program.image_texture_label(self.owner, tex, self.warn)
        vector, _ = self._source(tex.inputs['Vector'], groups)
        if vector is not None:
            node = vector.node
            uv_map = ((node.bl_idname == 'ShaderNodeUVMap' and not node.uv_map) or
                      (node.bl_idname == 'ShaderNodeTexCoord' and vector.name == 'UV'))
            if not uv_map:
                self.warn(f"{label}: its Vector input, driven by '{node.name}', is not "
                          "evaluated; the texture is mapped by the active render UV map")
        return self.textures.texture_id(tex.image, tex.extension, tex.interpolation, label)

    def _color(self, node, name, groups, quiet_link=False):
        if quiet_link:
            value = node.inputs[name].default_value
            return np.array(value[:3], dtype=np.float64)
        value = self._value(node.inputs[name], groups, node)
        return value if isinstance(value, np.ndarray) else np.full(3, value)

    def _float(self, node, name, groups, quiet=False):
        value = self._value(node.inputs[name], groups, node, quiet)
        return float(_LUMA @ value) if isinstance(value, np.ndarray) else value

    def lobe(self):
        """The material's diffuse lobe: the one of the largest share of its albedo (a mix of
        lobes is not one lobe; the others are rendered with it, with a warning)."""
        lit = [(weight, lobe) for weight, lobe in self.lobes if weight > 0.0]
        if not lit:
            return LAMBERT_LOBE
        weight, lobe = max(lit, key=lambda item: item[0])
        if any(other != lobe for _, other in lit):
            self.warn(f"{self.owner}: mixes diffuse lobes of different kinds or roughness; RSM "
                      "renders all of them as the one with the most albedo")
        return lobe

    def specular(self):
        """The material's specular lobe: the one of the largest share (others are left out,
        with a warning), or None."""
        lit = [spec for spec in self.specs if spec.weight > 0.0]
        if not lit:
            return None
        if len(lit) > 1:
            self.warn(f"{self.owner}: mixes {len(lit)} specular lobes; RSM renders the one with "
                      "the largest share")
        return max(lit, key=lambda spec: spec.weight)

    def _distribution(self, node):
        """Whether the node's distribution is Multiscatter GGX (GGX's others are rendered as
        GGX, with a warning)."""
        if node.distribution not in {'GGX', 'MULTI_GGX'}:
            self.warn(f"{self.owner}: '{node.name}' has the {node.distribution.title()} "
                      "distribution; RSM renders it as GGX")
        return node.distribution == 'MULTI_GGX'

    def _roughness(self, node, groups):
        roughness = self._float(node, 'Roughness', groups)
        # A NaN roughness (a driver's) would pass no clamp: the node's default then.
        return roughness if math.isfinite(roughness) else 0.5

    def closure(self, socket, groups=(), share=1.0):
        """(albedo RGB, emission RGB) of whatever shader feeds this shader socket; share is
        the product of the mix weights above it (what its lobe counts for)."""
        output, groups = self._source(socket, groups)
        if output is None:  # an unconnected shader socket renders black, as in Cycles
            return np.zeros(3), np.zeros(3)
        node = output.node
        kind = node.bl_idname
        if kind == 'ShaderNodeAddShader':
            a = self.closure(node.inputs[0], groups, share)
            b = self.closure(node.inputs[1], groups, share)
            return a[0] + b[0], a[1] + b[1]
        if kind == 'ShaderNodeMixShader' and not self.world:
            # A mix with a Transparent BSDF is the other shader with alpha (surface_detail).
            clear = surface_detail.transparent_side(self, node, groups)
            if clear is not None:
                return self.closure(node.inputs[3 - clear], groups, share)
        if not self.world and kind == 'ShaderNodeBsdfTransparent':
            return np.zeros(3), np.zeros(3)  # alpha 0 (surface_detail): no surface
        if kind == 'ShaderNodeMixShader':
            fac = min(max(self._float(node, 'Fac', groups), 0.0), 1.0)
            a = self.closure(node.inputs[1], groups, share * (1.0 - fac))
            b = self.closure(node.inputs[2], groups, share * fac)
            return (1.0 - fac) * a[0] + fac * b[0], (1.0 - fac) * a[1] + fac * b[1]
        if kind == 'ShaderNodeEmission' or (self.world and kind == 'ShaderNodeBackground'):
            emission = self._color(node, 'Color', groups) * self._float(node, 'Strength', groups)
            return np.zeros(3), emission
        if not self.world and kind == 'ShaderNodeBsdfDiffuse':
            self._count_closure()
            albedo = self._albedo(node, 'Color', groups)
            self.lobes.append((share * float(_LUMA @ albedo), LAMBERT_LOBE))
            return albedo, np.zeros(3)
        if not self.world and kind == 'ShaderNodeBsdfPrincipled':
            self._count_closure()
            albedo, emission, lobe, spec = self._principled(node, groups)
            self.lobes.append((share * float(_LUMA @ albedo), lobe))
            self.specs.append(spec._replace(weight=share))
            return albedo, emission
        # Blender 4.0 merged the Glossy and Anisotropic BSDFs into the node of the latter's name.
        if not self.world and kind in {'ShaderNodeBsdfGlossy', 'ShaderNodeBsdfAnisotropic'}:
            self._count_closure()
            color = self._color(node, 'Color', groups)
            self.warn(f"{self.owner}: Glossy BSDF '{node.name}': RSM renders its highlights of "
                      "the lights, not its reflections of other surfaces")
            self.specs.append(Specular(_SPEC_GLOSSY, share, self._roughness(node, groups),
                                       tint=tuple(float(c) for c in color),
                                       multiscatter=self._distribution(node)))
            return np.zeros(3), np.zeros(3)
        if not self.world and kind == 'ShaderNodeHoldout':
            self._count_closure()
            self.holdout = True
            return np.zeros(3), np.zeros(3)
        self.warn(f"{self.owner}: shader '{node.name}' ({node.bl_label}) is not supported; "
                  + ("it adds nothing to the background" if self.world
                     else "rendered grey diffuse"))
        return self.fallback[0].copy(), self.fallback[1].copy()

    def _count_closure(self):
        self.n_closures += 1
        if self.n_closures == 2 and (self.texture >= 0 or self.vertex_color is not None
                                     or self.holdout or self.program_color):
            self.warn(f"{self.owner}: a textured, colour-attribute or holdout shader is mixed "
                      "with another; RSM applies the texture, colour or holdout to the whole mix")

    def _principled(self, node, groups):
        albedo = self._albedo(node, 'Base Color', groups)
        emission = (self._color(node, _PRINCIPLED_EMISSION, groups)
                    * self._float(node, 'Emission Strength', groups))
        # Read only to say so; a texture on it (None) may make it non-zero too.
        transmission = (self._float(node, _PRINCIPLED_TRANSMISSION, groups, quiet=True)
                        if _PRINCIPLED_TRANSMISSION in node.inputs else 0.0)
        if transmission is None or transmission > 0.0:
            self.warn(f"{self.owner}: Principled BSDF '{node.name}' has a non-zero or textured "
                      f"{_PRINCIPLED_TRANSMISSION}; RSM renders it opaque")
        for name, what in _PRINCIPLED_UNRENDERED:
            if name in node.inputs:
                weight = self._float(node, name, groups, quiet=True)
                if weight is None or weight > 0.0:
                    self.warn(f"{self.owner}: Principled BSDF '{node.name}': its {what} is not "
                              "rendered")
        roughness = self._roughness(node, groups)
        lobe = (core.DIFFUSE_BURLEY, roughness) if _PRINCIPLED_BURLEY else LAMBERT_LOBE
        tint = self._value(node.inputs['Specular Tint'], groups, node)
        tint = tuple(float(t) for t in tint) if isinstance(tint, np.ndarray) else (float(tint),) * 3
        values = [self._float(node, name, groups) for name in ('Metallic', _PRINCIPLED_SPECULAR,
                                                               'IOR')]
        metallic, specular, ior = [v if math.isfinite(v) else d
                                   for v, d in zip(values, (0.0, 0.5, 1.5))]
        spec = Specular(_SPEC_PRINCIPLED, 1.0, roughness, metallic, specular, ior, tint,
                        self._distribution(node))
        return albedo, emission, lobe, spec


# ---------------------------------------------------------------------------------------------
# Lights

_LIGHT_TYPES = {'POINT': core.LIGHT_POINT, 'SPOT': core.LIGHT_SPOT, 'SUN': core.LIGHT_SUN,
                'AREA': core.LIGHT_AREA}


def _cycles_light_area(light, fields):
    """The area Cycles divides a normalized light's power by (Light::area in Cycles 4.x)."""
    if light.type in {'POINT', 'SPOT'}:
        return 4.0 * math.pi * fields["radius"] ** 2 or 4.0
    if light.type == 'AREA':
        area = fields["size_x"] * fields["size_y"]
        return area * math.pi / 4.0 if fields["shape"] == core.AREA_ELLIPSE else area
    half_angle = fields["radius"] / 2.0
    return math.pi * math.sin(half_angle) ** 2 if half_angle > 0.0 else 1.0


def light_row(ob, matrix, warn):
    """One row of the core's lights array for a light object, or None (skipped, with a warning).

    Power follows Cycles: colour (x blackbody colour when use_temperature) x energy
    x 2^exposure; an area light's size scales with the object, as in Cycles.
    """
    light = ob.data
    if light.type not in _LIGHT_TYPES:
        warn(f"Light '{ob.name}': type {light.type} is not supported; it is not rendered")
        return None
    color = np.array(light.color[:3], dtype=np.float64)
    if getattr(light, "use_temperature", False):
        color *= np.array(light.temperature_color[:3])
    power = color * light.energy * 2.0 ** getattr(light, "exposure", 0.0)
    fields = {"use_shadow": float(light.use_shadow), **props.light_fields(light)}
    if light.type in {'POINT', 'SPOT'}:
        fields["radius"] = light.shadow_soft_size
    if light.type == 'SPOT':
        fields["spot_size"] = light.spot_size
        fields["spot_blend"] = light.spot_blend
        fields["spot_cos"] = float(_SPOT_COS)
    elif light.type == 'SUN':
        fields["radius"] = light.angle
    elif light.type == 'AREA':
        rectangular = light.shape in {'RECTANGLE', 'ELLIPSE'}
        fields["size_x"] = light.size * np.linalg.norm(matrix[:3, 0])
        fields["size_y"] = ((light.size_y if rectangular else light.size)
                            * np.linalg.norm(matrix[:3, 1]))
        fields["shape"] = (core.AREA_ELLIPSE if light.shape in {'DISK', 'ELLIPSE'}
                           else core.AREA_RECTANGLE)
        power = power * _AREA_POWER_TO_CORE
        if getattr(light, "spread", math.pi) < math.pi:
            warn(f"Light '{ob.name}': area light spread is not supported; it spreads 180°")
    if not getattr(light, "normalize", True):
        # Unnormalized: Cycles does not divide by the area, i.e. the normalized power is
        # power x area.
        power = power * _cycles_light_area(light, fields)
    if light.use_nodes:
        warn(f"Light '{ob.name}': light nodes are not supported; its colour and power are used")
    if not (np.isfinite(matrix).all() and np.isfinite(power).all()
            and all(math.isfinite(v) for v in fields.values())):
        warn(f"Light '{ob.name}': non-finite (NaN or infinite) power, size or transform; "
             "it is not rendered")
        return None
    if (power < 0.0).any():
        warn(f"Light '{ob.name}': negative power is not supported; it is not rendered")
        return None
    if not np.linalg.norm(matrix[:3, 2]) > 0.0:
        warn(f"Light '{ob.name}' is scaled to zero along its axis and points nowhere; "
             "it is not rendered")
        return None
    return core.light_row(_LIGHT_TYPES[light.type], power, matrix=matrix, **fields)


# ---------------------------------------------------------------------------------------------
# Camera

def export_camera(camera, depsgraph):
    """The core's camera dict for a camera object; raises ExportError when there is none."""
    if camera is None:
        raise ExportError("The scene has no active camera")
    camera_eval = camera.evaluated_get(depsgraph)
    if camera_eval.type != 'CAMERA':
        raise ExportError(f"The active camera '{camera.name}' is not a camera object")
    data = camera_eval.data
    if data.type == 'PANO':
        raise ExportError(f"Camera '{camera.name}': panoramic cameras are not supported")
    to_world = np.array(camera_eval.matrix_world, dtype=np.float64)
    # The core gets the camera's rotation and position only: object scale does not zoom.
    scale = np.linalg.norm(to_world[:3, :3], axis=0)
    if not (np.isfinite(to_world).all() and (scale > 0.0).all()):
        raise ExportError(f"Camera '{camera.name}' has a degenerate or non-finite transform")
    to_world[:3, :3] /= scale
    # The image frame in camera space with shift, sensor fit and pixel aspect applied.
    corners = data.view_frame(scene=depsgraph.scene_eval)
    frame = np.array([tuple(corner) for corner in corners], dtype=np.float64)
    ortho = data.type == 'ORTHO'
    xy = frame[:, :2] if ortho else frame[:, :2] / -frame[:, 2:3]  # perspective: at distance 1
    plane = (xy[:, 0].min(), xy[:, 0].max(), xy[:, 1].min(), xy[:, 1].max())
    clip = (data.clip_start, data.clip_end)
    if not all(math.isfinite(v) for v in plane + clip):
        raise ExportError(f"Camera '{camera.name}' has non-finite lens or clipping values")
    return {"to_world": to_world, "ortho": ortho, "plane": plane, "clip": clip}
