"""A material's surface detail for the core's mat_detail row (csrc/rsm.h, RSM_DETAIL_COLUMNS):
its shading normal (a Normal Map or a Bump node on the Normal input of a Principled, Diffuse or
Glossy BSDF) and its alpha (the Principled BSDF's Alpha, a Mix Shader of a Transparent BSDF
with another shader), and the per-vertex tangents that tangent-space normal maps read.

Each value is read from an Image Texture linked straight into its socket (with the active
render UV map, as the base colour's texture is read), from the socket's constant, or, for a
node chain the material program can evaluate (an Image Texture through a Mapping, a ColorRamp
on a mask, a Math node on a height; shader_program.py), from the program's alpha or normal
output (core.DETAIL_PROGRAM in the row); what the program cannot evaluate is left out with a
warning naming the node and the material. A material with neither gives no row (None): a scene
without normal maps or alpha sends the core no new arrays.
"""

from typing import NamedTuple

import bpy
import numpy as np

from . import core

# Cycles' Normal Map node in tangent space: Blender 4.x scales the colour's x and y by the
# Strength (and brings z toward 1); 3.x blends the mapped normal with the surface's.
_STRENGTH_SCALES_TANGENT = bpy.app.version >= (4, 0, 0)
# Cycles' treatment of a perturbed normal near the shadow terminator (csrc/rsm.h's
# rsm_terminator): 3.x raises it where it would mirror the view below the surface and dims the
# light by Chiang's bump shadowing; 4.x dims the diffuse light by a microfacet shadowing.
_TERMINATOR = core.TERMINATOR_4X if bpy.app.version >= (4, 0, 0) else core.TERMINATOR_3X
_BSDFS = frozenset({'ShaderNodeBsdfPrincipled', 'ShaderNodeBsdfDiffuse', 'ShaderNodeBsdfGlossy',
                    'ShaderNodeBsdfAnisotropic'})
_SPACES = {'TANGENT': core.NORMAL_TANGENT, 'OBJECT': core.NORMAL_OBJECT,
           'WORLD': core.NORMAL_WORLD}


class Detail(NamedTuple):
    """A material's mat_detail row, and what its mesh must give: tangents of a UV map (its
    name, '' for the active render one; None: no tangents) and UVs (reads_uv)."""
    row: np.ndarray
    tangent_uv: object
    reads_uv: bool


class AlphaPlanes:
    """The alpha planes of the textures whose alpha is read: tex_alpha_offset per texture row
    and the planes in one array (row 0 at the bottom, as tex_pixels)."""

    def __init__(self):
        self.offsets = {}   # texture row -> offset in texels
        self._planes, self._count = [], 0

    def add(self, row, image, owner, warn):
        if row in self.offsets:
            return
        width, height = (int(v) for v in image.size)
        channels = image.channels
        if width * height == 0:
            alpha = np.ones(1, np.float32)  # a missing image: the texture table's 1 x 1 magenta
        elif channels < 4 and channels != 2:
            alpha = np.ones(width * height, np.float32)  # no alpha channel: opaque, as Cycles
        else:
            flat = np.empty(width * height * channels, dtype=np.float32)
            image.pixels.foreach_get(flat)
            alpha = flat.reshape(-1, channels)[:, channels - 1].copy()
            if not np.isfinite(alpha).all():
                warn(f"{owner}: image '{image.name}' has non-finite alpha; it reads opaque")
                alpha[~np.isfinite(alpha)] = 1.0
        self.offsets[row] = self._count
        self._planes.append(np.clip(alpha, 0.0, 1.0).astype(np.float32))
        self._count += len(alpha)

    def arrays(self, n_textures):
        """-> (tex_alpha_offset (N,) int32, tex_alpha (A,) float32), or (None, None) when no
        texture's alpha is read."""
        if not self.offsets:
            return None, None
        offsets = np.full(n_textures, -1, dtype=np.int32)
        for row, offset in self.offsets.items():
            offsets[row] = offset
        return offsets, np.concatenate(self._planes)


class _Reader:
    """Walks the shaders that feed a Surface socket for their normal and alpha inputs, with a
    _ShaderReader's link following (_source), values (_value) and textures (_image_texture)."""

    def __init__(self, shader_reader, alpha_planes, warn):
        self.r = shader_reader
        self.owner = shader_reader.owner
        self.alpha_planes = alpha_planes
        self.warn = warn
        self.bsdfs = []            # (node, groups) of the BSDFs reached
        self.alpha = 1.0           # the constant alpha factors' product
        self.alpha_texture = -1    # the texture row whose alpha multiplies it, or
                                   # core.DETAIL_PROGRAM: the program's alpha output
        self.reads_uv = False

    def walk(self, socket, groups):
        output, groups = self.r._source(socket, groups)
        if output is None:
            return
        node = output.node
        kind = node.bl_idname
        if kind == 'ShaderNodeMixShader':
            clear = transparent_side(self.r, node, groups)
            if clear is None:
                self.walk(node.inputs[1], groups)
                self.walk(node.inputs[2], groups)
                return
            # The factor is the second input's share: the surface's alpha when the Transparent
            # BSDF is the first, its complement when it is the second.
            self._alpha_factor(node, 'Fac', groups, complement=clear == 2)
            self._white(node.inputs[clear], groups)
            self.walk(node.inputs[3 - clear], groups)
        elif kind == 'ShaderNodeAddShader':
            self.walk(node.inputs[0], groups)
            self.walk(node.inputs[1], groups)
        elif kind == 'ShaderNodeBsdfTransparent':
            self.alpha = 0.0  # nothing but transparency: no surface at all
            self._white(socket, groups)
        elif kind in _BSDFS:
            self.bsdfs.append((node, groups))
            if kind == 'ShaderNodeBsdfPrincipled' and 'Alpha' in node.inputs:
                self._alpha_factor(node, 'Alpha', groups)

    def _white(self, socket, groups):
        """Warns when the Transparent BSDF feeding `socket` is not white (it tints what it lets
        through in Cycles; RSM lets all of it through)."""
        output, groups = self.r._source(socket, groups)
        color = self.r._value(output.node.inputs['Color'], groups, output.node, quiet=True)
        if color is None or np.any(np.asarray(color) < 1.0):
            self.warn(f"{self.owner}: Transparent BSDF '{output.node.name}' is not white; RSM "
                      "lets all the light through, as a white one")

    def _direct_texture(self, source, groups):
        """Whether an Image Texture node is read by the direct path (an image, the active
        render UV map as it is; else the material program reads it, where there is one)."""
        return source.image is not None and (self.r.compiler is None
                                             or self.r._plain_uv(source, groups))

    def _compiled(self, node, name, groups, output, complement=False):
        """Input `name` of `node` driven by a node chain, compiled as the program's output
        `output` (shader_program.Compiler.set_output): (True, None) when it varies over the
        surface, (False, its folded constant) when it does not, (False, None) when no chain
        drives it or there is no program to compile into."""
        compiler = self.r.compiler
        output_socket, _ = self.r._source(node.inputs[name], groups)
        if compiler is None or output_socket is None or \
                output_socket.node.type in {'RGB', 'VALUE'}:
            return False, None
        value = compiler.set_output(output, node.inputs[name], groups, complement)
        return value is None, value

    def _alpha_factor(self, node, name, groups, complement=False):
        """Multiplies the alpha by input `name` of `node`: an Image Texture's Alpha linked into
        it, a node chain (the program's alpha output, or its folded constant), or its value.
        The core multiplies the constant by one varying alpha: a second one reads its input's
        own value."""
        output, _ = self.r._source(node.inputs[name], groups)
        source = None if output is None else output.node
        varies = source is not None and source.type not in {'RGB', 'VALUE'}
        if varies and self.alpha_texture != -1:
            self.warn(f"{self.owner}: more than one varying value feeds the alpha; RSM uses the "
                      f"first, '{node.name}' reads its input's own value")
            value = node.inputs[name].default_value
        elif (varies and source.bl_idname == 'ShaderNodeTexImage' and output.name == 'Alpha'
              and not complement and self._direct_texture(source, groups)):
            row = self.r._image_texture(source, groups)
            self.alpha_planes.add(row, source.image, self.owner, self.warn)
            self.alpha_texture = row
            self.reads_uv = True
            return
        else:
            varying, value = self._compiled(node, name, groups, 'alpha', complement)
            if varying:
                self.alpha_texture = core.DETAIL_PROGRAM
                return
            if value is not None and complement:
                value = 1.0 - float(value)  # folded complemented: the factor itself
            if value is None:
                value = self.r._value(node.inputs[name], groups, node, quiet=True)
            if value is None:
                self.warn(f"{self.owner}: input '{name}' of '{node.name}' is driven by "
                          f"'{source.name}', which RSM does not evaluate for alpha; using the "
                          "input's own value")
                value = node.inputs[name].default_value
        value = float(np.mean(value)) if isinstance(value, np.ndarray) else float(value)
        value = min(max(value if np.isfinite(value) else 1.0, 0.0), 1.0)
        self.alpha *= 1.0 - value if complement else value

    def normal(self):
        """(normal space, texture row, strength, colour, strength_mix, bump distance, tangent
        UV map name, bump step in pixels) of the first BSDF's Normal input, or None."""
        linked = []
        for node, groups in self.bsdfs:
            if 'Normal' not in node.inputs:
                continue
            output, inner = self.r._source(node.inputs['Normal'], groups)
            if output is not None:
                linked.append((node, output, inner))
        if not linked:
            return None
        node, output, groups = linked[0]
        if any(o.node != output.node for _, o, _ in linked[1:]):
            self.warn(f"{self.owner}: its shaders read different normals; RSM uses the one of "
                      f"'{node.name}' for all of them")
        source = output.node
        if source.bl_idname == 'ShaderNodeNormalMap':
            return self._normal_map(source, groups)
        if source.bl_idname == 'ShaderNodeBump':
            return self._bump(source, groups)
        self.warn(f"{self.owner}: the Normal input of '{node.name}' is driven by "
                  f"'{source.name}', which RSM does not evaluate; the mesh's normal is used")
        return None

    def _texture_into(self, node, name, groups):
        """The texture row of an Image Texture whose Color is linked into input `name` (and
        read by the direct path), or None."""
        output, _ = self.r._source(node.inputs[name], groups)
        source = None if output is None else output.node
        if (source is not None and source.bl_idname == 'ShaderNodeTexImage'
                and output.name == 'Color' and self._direct_texture(source, groups)):
            self.reads_uv = True
            return self.r._image_texture(source, groups)
        return None

    def _normal_map(self, node, groups):
        space = _SPACES.get(node.space)
        if space is None:
            self.warn(f"{self.owner}: Normal Map '{node.name}' in {node.space.title()} space is "
                      "not supported; the mesh's normal is used")
            return None
        strength = self.r._float(node, 'Strength', groups)
        texture = self._texture_into(node, 'Color', groups)
        color = (0.5, 0.5, 1.0)
        if texture is None:
            varying, value = self._compiled(node, 'Color', groups, 'normal')
            if varying:
                texture = core.DETAIL_PROGRAM
            else:
                value = self.r._color(node, 'Color', groups) if value is None else value
                value = np.broadcast_to(np.nan_to_num(np.asarray(value, np.float64), nan=0.5), 3)
                color = tuple(min(max(float(c), 0.0), 1.0) for c in value)
        uv = node.uv_map if space == core.NORMAL_TANGENT else None
        return (space, -1 if texture is None else texture, strength, color,
                _STRENGTH_SCALES_TANGENT, 1.0, uv, 0.0)

    def _bump(self, node, groups):
        output, _ = self.r._source(node.inputs['Normal'], groups)
        if output is not None:
            self.warn(f"{self.owner}: the Normal input of Bump '{node.name}' is not evaluated; "
                      "the bump perturbs the mesh's normal")
        texture = self._texture_into(node, 'Height', groups)
        if texture is None:
            varying, value = self._compiled(node, 'Height', groups, 'height')
            if not varying:
                if value is None:  # warns when it is driven by something else
                    self.r._float(node, 'Height', groups)
                return None  # a constant height has no slope
            texture = core.DETAIL_PROGRAM
        strength = self.r._float(node, 'Strength', groups)
        distance = self.r._float(node, 'Distance', groups)
        # Cycles' step over the view's pixels: the Filter Width where the node has one (4.x),
        # else a whole pixel (3.x).
        step = self.r._float(node, 'Filter Width', groups) if 'Filter Width' in node.inputs \
            else 1.0
        step = min(max(step, 1e-3), 100.0) if np.isfinite(step) else 1.0
        return (core.NORMAL_BUMP, texture, strength, (0.5, 0.5, 1.0), False,
                -distance if node.invert else distance, None, step)


def transparent_side(shader_reader, mix, groups):
    """1 or 2: the input of a Mix Shader that a Transparent BSDF drives (the other does not),
    else None."""
    sides = []
    for i in (1, 2):
        output, _ = shader_reader._source(mix.inputs[i], groups)
        sides.append(output is not None and output.node.bl_idname == 'ShaderNodeBsdfTransparent')
    if sides[0] == sides[1]:
        return None
    return 1 if sides[0] else 2


def read_detail(surface, shader_reader, alpha_planes, warn):
    """The Detail of the shaders feeding Surface socket `surface`, or None when the material
    has neither a normal input nor alpha."""
    reader = _Reader(shader_reader, alpha_planes, warn)
    reader.walk(surface, ())
    normal = reader.normal()
    alpha, alpha_texture = reader.alpha, reader.alpha_texture
    if normal is None and alpha >= 1.0 and alpha_texture == -1:
        return None
    if alpha <= 0.0:
        alpha_texture = -1
    space, texture, strength, color, mix, distance, uv, step = normal or (
        core.NORMAL_NONE, -1, 1.0, (0.5, 0.5, 1.0), False, 1.0, None, 0.0)
    if not (np.isfinite(strength) and np.isfinite(distance)):
        warn(f"{shader_reader.owner}: its normal's Strength or Distance is not finite; the "
             "mesh's normal is used")
        space, texture, uv = core.NORMAL_NONE, -1, None
    row = core.detail_row(space, texture, max(strength, 0.0), color, mix, distance, step,
                          _TERMINATOR if normal else core.TERMINATOR_NONE, alpha=alpha,
                          alpha_texture=alpha_texture)
    return Detail(row, uv, reader.reads_uv)


def object_detail(detail, matrix):
    """The Detail of an Object-space normal map for an object of 4 x 4 world matrix `matrix`:
    its row with the object's normal transform (the inverse transpose of the linear part, as
    a cofactor matrix whose sign keeps mirrored objects' normals out; the core normalizes).
    Any other detail, or no matrix, is returned as it is."""
    if detail is None or detail.row[0] != core.NORMAL_OBJECT or matrix is None:
        return detail
    m = np.array(matrix, dtype=np.float64)[:3, :3]
    c0, c1, c2 = m[:, 0], m[:, 1], m[:, 2]
    cofactor = np.stack([np.cross(c1, c2), np.cross(c2, c0), np.cross(c0, c1)], axis=-1)
    if np.linalg.det(m) < 0.0:
        cofactor = -cofactor
    if not np.isfinite(cofactor).all() or not np.abs(cofactor).max() > 0.0:
        cofactor = np.eye(3)
    cofactor /= np.abs(cofactor).max()  # any scale: the core normalizes the result
    start = core.DETAIL_COLUMNS.index("obj_00")
    row = detail.row.copy()
    row[start:start + 9] = cofactor.reshape(9)
    return detail._replace(row=row)


def detail_arrays(details):
    """mat_detail (M, len(DETAIL_COLUMNS)) float32 of per-row Details (None: nothing), or None
    when no row has any."""
    if all(d is None for d in details):
        return None
    plain = core.detail_row()
    return np.stack([plain if d is None else d.row for d in details]).astype(np.float32)


# ---------------------------------------------------------------------------------------------
# Tangents

def mesh_tangents(mesh, uv_name, tri_loops, corner_normals, co, tri_vertices, uvs, label, warn):
    """(3T, 4) float32 object-space tangent and bitangent sign per triangle corner of `mesh` for
    UV map uv_name ('' the active render one): Blender's MikkTSpace tangents
    (mesh.calc_tangents), or, for a mesh it cannot do them for (n-gons), tangents from each
    triangle's UV derivatives, with a warning."""
    layers = mesh.uv_layers
    layer = layers.get(uv_name) if uv_name else next((l for l in layers if l.active_render), None)
    if layer is None:
        warn(f"{label}: no UV map '{uv_name or '(active render)'}' for its normal map; the "
             "mesh's normal is used")
        return np.zeros((len(tri_loops), 4), np.float32)
    if not layer.active_render:
        warn(f"{label}: its normal map's UV map '{layer.name}' is not the active render one; "
             "the tangents follow it, the texture is read with the active render UV map")
    try:
        mesh.calc_tangents(uvmap=layer.name)
    except RuntimeError as error:
        warn(f"{label}: Blender cannot compute its tangents ({error}); they are taken from each "
             "triangle's UVs")
        return _triangle_tangents(co, tri_vertices, corner_normals[tri_loops], uvs)
    n = len(mesh.loops)
    tangent = np.empty(n * 3, np.float32)
    sign = np.empty(n, np.float32)
    mesh.loops.foreach_get("tangent", tangent)
    mesh.loops.foreach_get("bitangent_sign", sign)
    out = np.concatenate([tangent.reshape(-1, 3), sign[:, None]], axis=1)[tri_loops]
    mesh.free_tangents()
    return out


def _triangle_tangents(co, tri_vertices, normals, uvs):
    """Per corner: the direction of increasing u over its triangle, made orthogonal to the
    corner's normal, and the sign of the UV map's handedness."""
    p = co[tri_vertices].reshape(-1, 3, 3).astype(np.float64)
    uv = (np.zeros((len(tri_vertices), 2)) if uvs is None else uvs).reshape(-1, 3, 2)
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    d1, d2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    inv = np.where(np.abs(det) > 1e-20, 1.0 / np.where(det == 0, 1, det), 0.0)
    t = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * inv[:, None]
    b = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * inv[:, None]
    n = normals.reshape(-1, 3, 3).astype(np.float64)
    t = np.repeat(t[:, None], 3, axis=1)
    t -= n * np.einsum('tci,tci->tc', t, n)[..., None]
    length = np.linalg.norm(t, axis=-1, keepdims=True)
    t = np.where(length > 1e-20, t / np.where(length > 0, length, 1), 0.0)
    sign = np.where(np.einsum('tci,tci->tc', np.cross(n, t), b[:, None]) < 0, -1.0, 1.0)
    return np.concatenate([t, sign[..., None]], axis=-1).reshape(-1, 4).astype(np.float32)


def transform_tangents(matrices, tangents):
    """(K, 4, 4) matrices applied to (C, 4) object-space tangents and signs -> (K, C, 4): the
    tangent as a direction (normalized; zero stays zero) and the sign flipped for a mirroring
    matrix, so that B = sign (N x T) in world space is the object's bitangent carried over."""
    linear = matrices[:, :3, :3]
    t = tangents[:, :3].astype(np.float64) @ linear.transpose(0, 2, 1)
    length = np.linalg.norm(t, axis=-1, keepdims=True)
    good = np.isfinite(length) & (length > 0)
    t = np.where(good, t / np.where(good, length, 1.0), 0.0)
    det = np.linalg.det(linear)
    sign = tangents[None, :, 3] * np.where(det < 0, -1.0, 1.0)[:, None]
    return np.concatenate([t, sign[..., None]], axis=-1)
