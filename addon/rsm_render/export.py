"""Blender scene -> the core's scene dict (see core.py). The only module that reads scene data.

export_scene() walks the evaluated depsgraph once: meshes (modifiers, instances and instanced
collections included) become one flat array of per-corner vertices in world space, material
slots a global material table, light objects rows of the lights array. Bulk data is read with
foreach_get into numpy; there is no Python loop per vertex or triangle.
"""

import math

import bpy
import numpy as np

from . import core, props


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
_PRINCIPLED_EMISSION = 'Emission Color' if bpy.app.version >= (4, 0, 0) else 'Emission'
_PRINCIPLED_TRANSMISSION = ('Transmission Weight' if bpy.app.version >= (4, 0, 0)
                            else 'Transmission')
_SPOT_COS = bpy.app.version < (4, 0, 0)  # Cycles' spot intensity had a cos factor before 4.0
# An area light of power P has radiance P/(4A) in Cycles 3.x (the core's unit) and P/(pi A) in
# 4.x: measured 62.4 and 79.6 W/m^2 under a 1000 W light 2 m away (P/(4d^2), P/(pi d^2)).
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
            if not getattr(ob, "visible_camera", True):  # Object > Visibility > Camera
                # The core has no per-object ray visibility: leaving the object out is the
                # closest to an unseen object, at the cost of its shadow and bounce.
                warn(f"Object '{ob.name}' is invisible to the camera: RSM leaves it out, so it "
                     "casts no shadow and bounces no light either")
                continue
            geometry.add(ob, instance.matrix_world)
    positions, normals, tri_material = geometry.finish()
    mat_albedo, mat_emission = materials.arrays()
    return {
        "positions": positions,
        "normals": normals,
        "triangles": np.arange(len(positions), dtype=np.uint32).reshape(-1, 3),
        "tri_material": tri_material,
        "mat_albedo": mat_albedo,
        "mat_emission": mat_emission,
        "light_names": light_names,  # for the render report; the core ignores it
        "lights": (np.stack(lights) if lights
                   else np.zeros((0, len(core.LIGHT_COLUMNS)), dtype=np.float32)),
        "camera": camera_dict,
        "background": world_background(scene.world, warn),
    }


# ---------------------------------------------------------------------------------------------
# Geometry

def read_mesh(mesh):
    """Triangles of a mesh in object space with one vertex per triangle corner.

    Returns (positions (3T, 3) float32, normals (3T, 3) float32, material_index (T,) int32) or
    None for a mesh without faces. Normals are Blender's corner normals, which already are the
    face normal on flat faces and honour sharp edges, auto smooth and custom normals.
    """
    mesh.calc_loop_triangles()
    n_tris = len(mesh.loop_triangles)
    if n_tris == 0:
        return None
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    tri_vertices = np.empty(n_tris * 3, dtype=np.int32)
    mesh.loop_triangles.foreach_get("vertices", tri_vertices)
    tri_loops = np.empty(n_tris * 3, dtype=np.int32)
    mesh.loop_triangles.foreach_get("loops", tri_loops)
    material_index = np.empty(n_tris, dtype=np.int32)
    mesh.loop_triangles.foreach_get("material_index", material_index)
    corner_normals = np.empty(len(mesh.loops) * 3, dtype=np.float32)
    if _HAS_CORNER_NORMALS:
        mesh.corner_normals.foreach_get("vector", corner_normals)
    else:
        mesh.calc_normals_split()
        mesh.loops.foreach_get("normal", corner_normals)
    positions = co.reshape(-1, 3)[tri_vertices]
    normals = corner_normals.reshape(-1, 3)[tri_loops]
    return positions, normals, material_index


def transform_points(matrices, points):
    """(K, 4, 4) affine matrices applied to (V, 3) points -> (K, V, 3) float64."""
    return points @ matrices[:, :3, :3].transpose(0, 2, 1) + matrices[:, None, :3, 3]


def transform_normals(matrices, normals):
    """(K, 4, 4) matrices applied to (V, 3) normals -> (K, V, 3) unit normals, float64.

    Normals transform by the inverse transpose of the linear part. Its multiple, the cofactor
    matrix (columns c1 x c2, c2 x c0, c0 x c1 of the columns c of the linear part), exists for
    singular matrices too (an object scaled flat keeps the normal of its plane); the sign of the
    determinant keeps normals of mirrored (negatively scaled) objects pointing out. Normals that
    come out zero or non-finite are set to zero, which tells the core to use the face normal.
    """
    c0, c1, c2 = (matrices[:, :3, i] for i in range(3))
    cofactor = np.stack([np.cross(c1, c2), np.cross(c2, c0), np.cross(c0, c1)], axis=-1)
    det = np.einsum('ki,ki->k', c0, cofactor[:, :, 0])
    cofactor *= np.where(det < 0.0, -1.0, 1.0)[:, None, None]
    n = normals @ cofactor.transpose(0, 2, 1)
    length = np.sqrt(np.einsum('kvi,kvi->kv', n, n))
    good = np.isfinite(length) & (length > 0.0)
    n /= np.where(good, length, 1.0)[..., None]
    n[~good] = 0.0
    return n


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
        positions, normals, material_index = mesh_data
        return positions, normals, material_index, np.unique(material_index)

    def add(self, ob, matrix_world):
        key = self._mesh_key(ob)
        if key not in self.meshes:
            self.meshes[key] = self._triangulate(ob)
        mesh = self.meshes[key]
        if mesh is None:
            return
        material_ids = self.materials.slot_ids(ob, mesh[3])
        group = self.groups.setdefault((key, material_ids, ob.name), [])
        group.append(np.array(matrix_world, dtype=np.float64))

    def finish(self):
        """-> positions (V, 3), normals (V, 3) float32, tri_material (V/3,) int32."""
        n_corners = sum(len(self.meshes[key][0]) * len(matrices)
                        for (key, _, _), matrices in self.groups.items())
        positions = np.empty((n_corners, 3), dtype=np.float32)
        normals = np.empty((n_corners, 3), dtype=np.float32)
        tri_material = np.empty(n_corners // 3, dtype=np.int32)
        start = 0
        for (key, material_ids, name), matrices in self.groups.items():
            local_positions, local_normals, material_index, _ = self.meshes[key]
            matrices = np.stack(matrices)
            n_tris = len(material_index)
            end = start + len(matrices) * 3 * n_tris
            world = transform_points(matrices, local_positions)
            # NaN/inf from the mesh or the matrix, or beyond float32: refuse the render and say
            # where, rather than draw a scene that is not the one the user made.
            finite = np.abs(world) <= _FLOAT32_MAX
            if not finite.all():
                n_bad = int(np.count_nonzero(~finite.reshape(-1, 9).all(-1)))
                raise ExportError(f"Object '{name}' has {n_bad} triangles with non-finite vertex "
                                  "positions (NaN or infinite); fix the mesh or its transform")
            positions[start:end] = world.reshape(-1, 3)
            normals[start:end] = transform_normals(matrices, local_normals).reshape(-1, 3)
            # Blender clamps a face's material index to the last slot.
            slot = np.clip(material_index, 0, len(material_ids) - 1)
            tri_material[start // 3:end // 3] = np.tile(np.asarray(material_ids)[slot],
                                                        len(matrices))
            start = end
        return positions, normals, tri_material


# ---------------------------------------------------------------------------------------------
# Materials

class MaterialTable:
    """Global material table: one row per distinct Blender material (plus the grey fallback)."""

    def __init__(self, warn):
        self.warn = warn
        self.albedo = []
        self.emission = []
        self.index = {}   # material address (None: the grey fallback) -> row

    def _row(self, key, albedo, emission):
        self.index[key] = len(self.albedo)
        self.albedo.append(albedo)
        self.emission.append(emission)
        return self.index[key]

    def material_id(self, material):
        if material is None:
            if None not in self.index:
                self._row(None, GREY_ALBEDO, BLACK)
            return self.index[None]
        key = material.as_pointer()
        if key not in self.index:
            self._row(key, *material_closure(material, self.warn))
        return self.index[key]

    def slot_ids(self, ob, used_slots):
        """Material row per material slot of ob, as a tuple; only used slots are resolved."""
        slots = ob.material_slots
        if len(slots) == 0:
            self.warn(f"Object '{ob.name}' has no material; rendered grey diffuse")
            return (self.material_id(None),)
        ids = [0] * len(slots)
        for slot in np.unique(np.clip(used_slots, 0, len(slots) - 1)):
            material = slots[int(slot)].material
            if material is None:
                self.warn(f"Object '{ob.name}': material slot {int(slot) + 1} is empty; "
                          "rendered grey diffuse")
            ids[int(slot)] = self.material_id(material)
        return tuple(ids)

    def arrays(self):
        """-> mat_albedo (M, 3) in [0, 1], mat_emission (M, 3) >= 0, float32."""
        albedo = np.array(self.albedo, dtype=np.float32).reshape(-1, 3)
        emission = np.array(self.emission, dtype=np.float32).reshape(-1, 3)
        return np.clip(albedo, 0.0, 1.0), np.maximum(emission, 0.0)


def material_closure(material, warn):
    """(albedo, emission) of a Blender material as RSM renders it.

    Read from the node tree as Cycles sees it (the active output for target ALL or CYCLES);
    a material without nodes is a diffuse surface of its viewport colour, as in Cycles.
    """
    if not material.use_nodes or material.node_tree is None:
        albedo, emission = np.array(material.diffuse_color[:3], dtype=np.float64), np.zeros(3)
    else:
        output = material.node_tree.get_output_node('CYCLES')
        if output is None:
            warn(f"Material '{material.name}' has no Material Output node for Cycles; "
                 "rendered grey diffuse")
            return GREY_ALBEDO, BLACK
        reader = _ShaderReader(f"Material '{material.name}'", warn, world=False)
        albedo, emission = reader.closure(output.inputs['Surface'])
    if not (np.isfinite(albedo).all() and np.isfinite(emission).all()):
        warn(f"Material '{material.name}' has a non-finite (NaN or infinite) colour or "
             "strength; rendered grey diffuse")
        return GREY_ALBEDO, BLACK
    return tuple(albedo), tuple(emission)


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
    exact; reroutes, muted nodes and node groups are followed. Inputs driven by anything other
    than an RGB or Value node use the socket's own value, with a warning.
    """

    def __init__(self, owner, warn, world):
        self.owner = owner
        self.warn = warn
        self.world = world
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

    def _color(self, node, name, groups):
        value = self._value(node.inputs[name], groups, node)
        return value if isinstance(value, np.ndarray) else np.full(3, value)

    def _float(self, node, name, groups, quiet=False):
        value = self._value(node.inputs[name], groups, node, quiet)
        return float(_LUMA @ value) if isinstance(value, np.ndarray) else value

    def closure(self, socket, groups=()):
        """(albedo RGB, emission RGB) of whatever shader feeds this shader socket."""
        output, groups = self._source(socket, groups)
        if output is None:  # an unconnected shader socket renders black, as in Cycles
            return np.zeros(3), np.zeros(3)
        node = output.node
        kind = node.bl_idname
        if kind == 'ShaderNodeAddShader':
            a, b = self.closure(node.inputs[0], groups), self.closure(node.inputs[1], groups)
            return a[0] + b[0], a[1] + b[1]
        if kind == 'ShaderNodeMixShader':
            fac = min(max(self._float(node, 'Fac', groups), 0.0), 1.0)
            a, b = self.closure(node.inputs[1], groups), self.closure(node.inputs[2], groups)
            return (1.0 - fac) * a[0] + fac * b[0], (1.0 - fac) * a[1] + fac * b[1]
        if kind == 'ShaderNodeEmission' or (self.world and kind == 'ShaderNodeBackground'):
            emission = self._color(node, 'Color', groups) * self._float(node, 'Strength', groups)
            return np.zeros(3), emission
        if not self.world and kind == 'ShaderNodeBsdfDiffuse':
            return self._color(node, 'Color', groups), np.zeros(3)
        if not self.world and kind == 'ShaderNodeBsdfPrincipled':
            return self._principled(node, groups)
        self.warn(f"{self.owner}: shader '{node.name}' ({node.bl_label}) is not supported; "
                  + ("it adds nothing to the background" if self.world
                     else "rendered grey diffuse"))
        return self.fallback[0].copy(), self.fallback[1].copy()

    def _principled(self, node, groups):
        albedo = self._color(node, 'Base Color', groups)
        emission = (self._color(node, _PRINCIPLED_EMISSION, groups)
                    * self._float(node, 'Emission Strength', groups))
        # Read only to say so; a texture on them (None) may make them non-zero too.
        weights = {name: self._float(node, name, groups, quiet=True)
                   for name in ('Metallic', _PRINCIPLED_TRANSMISSION) if name in node.inputs}
        lobes = [name for name, weight in weights.items() if weight is None or weight > 0.0]
        if lobes:
            self.warn(f"{self.owner}: Principled BSDF '{node.name}' has a non-zero or "
                      f"textured {' and '.join(lobes)}; RSM renders it fully diffuse with its "
                      "Base Color")
        return albedo, emission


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
