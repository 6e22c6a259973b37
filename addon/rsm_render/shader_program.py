"""Material programs: the shader nodes that feed a closure's colour, its alpha and a Normal
Map's colour or a Bump's height compiled into the core's flat program (csrc/rsm_program.h),
as Cycles compiles its nodes for SVM.

A program is a list of int32 words over a register file of floats; each node output gets its
own registers (a float one, or three for a colour or vector), each node one instruction.
Nodes whose inputs are all constant are run at compile time (folded) by the core's own
evaluator (core.program_fold), so a program holds only what varies over the surface, and a
graph that is constant throughout is no program at all. Sockets convert as Cycles converts
them: colour to float by its luminance, vector to float by its mean, float to both by
repetition; a Separate node's outputs are its input's registers.

The opcodes, their operands and the enums' names come from the core (core.PROGRAM_OPS), so
that the add-on and csrc/rsm_program.h cannot disagree.
"""

import math

import numpy as np

from . import core

_OPS = {name: (index, signature, enums)
        for index, (name, signature, enums) in enumerate(core.PROGRAM_OPS)}
# Opcodes that read the surface (texture, per-vertex inputs): never folded.
_VARYING = frozenset({'UV', 'GENERATED', 'OBJECT', 'ATTRIBUTE', 'IMAGE'})
_TABLE = core.PROGRAM_TABLE
_FLOAT32_MAX = float(np.finfo(np.float32).max)

# The Mix node: ShaderNodeMixRGB (3.x, and still in 4.x files) and ShaderNodeMix (from 3.4),
# whose sockets of each data type share names and differ by identifier.
_MIX_SOCKETS = {'FLOAT': ('Factor_Float', 'A_Float', 'B_Float', 'Result_Float'),
                'VECTOR': ('Factor_Vector', 'A_Vector', 'B_Vector', 'Result_Vector'),
                'RGBA': ('Factor_Float', 'A_Color', 'B_Color', 'Result_Color')}
# Separate and combine nodes: {bl_idname: colour model conversion (None: plain components)}.
_SEPARATE = {'ShaderNodeSeparateRGB': None, 'ShaderNodeSeparateXYZ': None,
             'ShaderNodeSeparateHSV': 'RGB_TO_HSV', 'ShaderNodeSeparateColor': 'mode'}
_COMBINE = {'ShaderNodeCombineRGB': None, 'ShaderNodeCombineXYZ': None,
            'ShaderNodeCombineHSV': 'HSV_TO_RGB', 'ShaderNodeCombineColor': 'mode'}
_MODE_FROM_RGB = {'RGB': None, 'HSV': 'RGB_TO_HSV', 'HSL': 'RGB_TO_HSL'}
_MODE_TO_RGB = {'RGB': None, 'HSV': 'HSV_TO_RGB', 'HSL': 'HSL_TO_RGB'}
# Where Blender 3.x and 4.x differ (the Mix node, Separate/Combine Color against RGB and HSV),
# each node is read by its own type: Blender 3.4 has both Mix nodes, and 4.x still opens
# files with the legacy ones.


class Unsupported(Exception):
    """A node (or one of its settings) the program cannot evaluate; the message says what."""


def _f32_bits(value):
    return int(np.array([value], dtype=np.float32).view(np.int32)[0])


class Program:
    """One material's compiled program: its words (rsm_program.h's layout) and what it reads."""

    def __init__(self, words, uses_generated, uses_object, attribute, uv_maps=()):
        self.words = np.asarray(words, dtype=np.int32)
        self.uses_generated, self.uses_object = uses_generated, uses_object
        self.uv_maps = frozenset(uv_maps)  # the names of the UV maps it reads
        self.attribute = attribute  # the colour attribute it reads ('' active render) or None

    @property
    def has_color(self):
        """Whether it computes the material's colour (a program may give only its alpha or its
        normal's input, surface_detail.py)."""
        return int(self.words[3]) >= 0


class Compiler:
    """Compiles the node graphs feeding one material's inputs into one program.

    owner: "Material 'name'" for warnings; warn: callable(message); textures: the
    TextureTable Image Texture nodes are added to; uv_index: callable(UV map name ('' the
    active render one)) -> the scene's UV map index; source: _ShaderReader._source (follows
    reroutes, muted nodes and groups); alpha_planes: the surface_detail.AlphaPlanes that the
    textures whose Alpha output a program reads get their alpha plane in (None: none, their
    Alpha reads 1)."""

    def __init__(self, owner, warn, textures, uv_index, source, alpha_planes=None):
        self.owner, self.warn, self.textures = owner, warn, textures
        self.alpha_planes = alpha_planes
        self.uv_index, self.source = uv_index, source
        self.n_regs = 0
        self.known = {}       # register -> its constant value (folded or given)
        self.read = set()     # registers the emitted code reads
        self.code = []
        self.cache = {}       # (output socket address, groups) -> (kind, register)
        self.outputs = {"color": -1, "alpha": -1, "normal": -1}
        self.uses_generated = self.uses_object = False
        self.attribute = None

    # ------------------------------------------------------------ registers and code

    def _alloc(self, width):
        reg = self.n_regs
        self.n_regs += width
        if self.n_regs > core.PROGRAM_MAX_REGS:
            raise Unsupported(f"more than {core.PROGRAM_MAX_REGS} registers")
        return reg

    def const(self, value):
        """(kind, register) of a constant float or RGB/XYZ triple."""
        values = np.atleast_1d(np.asarray(value, dtype=np.float64))[:3]
        if not np.isfinite(values).all():
            values = np.where(np.isfinite(values), values, 0.0)
        reg = self._alloc(len(values))
        for i, v in enumerate(values):
            self.known[reg + i] = float(np.float32(v))
        return ('v' if len(values) == 3 else 'f', reg)

    def is_const(self, val):
        kind, reg = val
        return all(r in self.known for r in range(reg, reg + (3 if kind == 'v' else 1)))

    def value_of(self, val):
        kind, reg = val
        if kind == 'f':
            return self.known[reg]
        return np.array([self.known[reg + i] for i in range(3)])

    def emit(self, name, *operands):
        """Appends (or folds) one instruction. operands follow the opcode's signature: a
        (kind, register) for a register read, None for a register written (allocated here),
        ints for enums, flags and indices, floats for constants, an array for a table.
        Returns the written registers' (kind, register), in order."""
        index, signature, enums = _OPS[name]
        words, outs, reads = [index], [], []
        for letter, operand in zip(signature, operands, strict=True):
            if letter in 'FV':
                reg = self._alloc(3 if letter == 'V' else 1)
                outs.append(('v' if letter == 'V' else 'f', reg))
                words.append(reg)
            elif letter in 'fv':
                kind, reg = self.convert(operand, letter)
                reads.append((kind, reg))
                words.append(reg)
            elif letter == 'k':
                words.append(_f32_bits(operand))
            elif letter == 'T':
                words.extend(np.asarray(operand, dtype=np.float32).reshape(-1).view(np.int32))
            else:
                words.append(int(operand))
        if name not in _VARYING and all(self.is_const(r) for r in reads):
            regs = np.zeros(self.n_regs, dtype=np.float32)
            for reg, v in self.known.items():
                regs[reg] = v
            core.program_fold(np.array(words, dtype=np.int32), regs)
            for kind, reg in outs:
                for i in range(3 if kind == 'v' else 1):
                    # The core takes finite constants only: NaN folds to 0, an overflow to the
                    # largest float of its sign.
                    v = float(regs[reg + i])
                    self.known[reg + i] = v if math.isfinite(v) else (
                        0.0 if math.isnan(v) else math.copysign(_FLOAT32_MAX, v))
        else:
            for kind, reg in reads:
                self.read.update(range(reg, reg + (3 if kind == 'v' else 1)))
            self.code.extend(words)
        return outs[0] if len(outs) == 1 else tuple(outs)

    def convert(self, val, letter, socket_type='RGBA'):
        """val as a float ('f') or a triple ('v'): colour -> float by luminance, vector ->
        float by the mean (Cycles' conversions), float -> triple by repetition."""
        kind, reg = val[:2]
        want = 'v' if letter in 'vV' else 'f'
        if kind == want:
            return kind, reg
        if want == 'v':
            return self.emit('SPLAT', None, (kind, reg))
        source_type = val[2] if len(val) > 2 else socket_type
        return self.emit('AVERAGE' if source_type == 'VECTOR' else 'LUMA', None, (kind, reg))

    # ------------------------------------------------------------ inputs and outputs

    def input(self, socket, groups, default_vector=None):
        """(kind, register, socket type) of an input socket: its link compiled, or its own
        value. default_vector: what an unlinked vector input of a texture reads ('UV': the
        active render UV map, or 'GENERATED')."""
        output, found = self.source(socket, groups)
        if output is None:  # found: the unlinked socket whose own value applies
            if default_vector == 'UV':
                return self.coordinates('UV', '')
            if default_vector == 'GENERATED':
                return self.coordinates('GENERATED')
            return self._socket_value(found)
        key = (output.as_pointer(), tuple(g.as_pointer() for g in found))
        if key in self.cache:
            return self.cache[key]
        try:
            val = self.node_output(output, found)
        except (Unsupported, KeyError, IndexError, AttributeError, TypeError, ValueError) as why:
            # A node variant read wrong (a socket or setting this Blender names otherwise)
            # must not stop the export either: the input's own value, and the reason.
            self.warn(f"{self.owner}: node '{output.node.name}' ({output.node.bl_label}) "
                      f"feeding '{socket.name}' is not evaluated ({why}); the input's own "
                      "value is used")
            val = self._socket_value(socket)
        val = (val[0], val[1], output.type)
        self.cache[key] = val
        return val

    def coordinates(self, kind, uv_map=''):
        """The surface's coordinates: 'UV' (of a UV map by name, '' the active render one),
        'GENERATED' or 'OBJECT'; one instruction for all the nodes that read the same."""
        key = (kind, uv_map)
        if key not in self.cache:
            if kind == 'UV':
                self.cache[key] = self.emit('UV', None, self.uv_index(uv_map))
            else:
                self.uses_generated |= kind == 'GENERATED'
                self.uses_object |= kind == 'OBJECT'
                self.cache[key] = self.emit(kind, None)
        return self.cache[key]

    def _socket_value(self, socket):
        value = getattr(socket, "default_value", 0.0)
        try:
            return self.const(np.array(value[:3], dtype=np.float64))
        except TypeError:
            return self.const(float(value))

    def set_output(self, name, socket, groups, complement=False):
        """Compiles what feeds `socket` as the program's output `name`: 'color', 'alpha',
        'normal' (a Normal Map's Color) or 'height' (a Bump's Height, a float, repeated in the
        normal output's three registers: what csrc/rsm.h's RSM_DETAIL_PROGRAM reads for a
        Bump). complement: the output is 1 minus the value (a Transparent mix's factor when
        the Transparent BSDF is its second shader). Returns its constant value (a float or an
        RGB array) when it does not vary over the surface, else None."""
        letter = 'f' if name in ('alpha', 'height') else 'v'
        val = self.convert(self.input(socket, groups), letter)
        if complement:
            val = self.emit('MATH', None, _OPS['MATH'][2].index('SUBTRACT'), 0, self.const(1.0),
                            val, self.const(0.0))
        if self.is_const(val):
            return self.value_of(val)
        if name == 'height':
            name, letter, val = 'normal', 'v', self.emit('SPLAT', None, val)
        self.outputs[name] = val[1]
        self.read.update(range(val[1], val[1] + (1 if letter == 'f' else 3)))
        return None

    def program(self):
        """The Program, or None when no output varies."""
        if all(reg < 0 for reg in self.outputs.values()):
            return None
        consts = sorted(r for r in self.read if r in self.known)
        words = [max(self.n_regs, 1), len(consts), len(self.code), self.outputs["color"],
                 self.outputs["alpha"], self.outputs["normal"]]
        for reg in consts:
            words += [reg, _f32_bits(self.known[reg])]
        uv_maps = {key[1] for key in self.cache if isinstance(key, tuple) and key[0] == 'UV'}
        return Program(words + self.code, self.uses_generated, self.uses_object, self.attribute,
                       uv_maps)

    # ------------------------------------------------------------ nodes

    def node_output(self, output, groups):
        node = output.node
        kind = node.bl_idname
        handler = _NODES.get(kind)
        if handler is None:
            raise Unsupported("RSM does not evaluate this node")
        return handler(self, node, output, groups)

    def _in(self, node, name, groups, default_vector=None):
        return self.input(node.inputs[name], groups, default_vector)

    def _by_identifier(self, sockets, identifier):
        for s in sockets:
            if s.identifier == identifier:
                return s
        raise Unsupported(f"no socket '{identifier}'")


def _out_index(node, output):
    return [s.identifier for s in node.outputs].index(output.identifier)


def _rgb(c, node, output, groups):
    return c.const(np.array(node.outputs[0].default_value[:3]))


def _value(c, node, output, groups):
    return c.const(float(node.outputs[0].default_value))


def image_texture_label(owner, node, warn):
    """The warnings' prefix for an Image Texture node, warning of what is read otherwise than
    Cycles reads it (a projection but Flat, UDIM tiles)."""
    label = f"{owner}: image texture '{node.name}'"
    if node.projection != 'FLAT':
        warn(f"{label}: {node.projection.lower()} projection is not supported; it is mapped "
             "flat")
    if node.image.source == 'TILED':
        warn(f"{label}: UDIM tiles are not supported; the first tile is used")
    return label


def _image(c, node, output, groups):
    if node.image is None:  # Cycles' missing image: magenta, opaque
        return c.const(1.0) if output.name == 'Alpha' else c.const((1.0, 0.0, 1.0))
    label = image_texture_label(c.owner, node, c.warn)
    if output.name not in ('Color', 'Alpha'):
        raise Unsupported(f"output {output.name}")
    texture = c.textures.texture_id(node.image, node.extension, node.interpolation, label)
    if output.name == 'Alpha' and c.alpha_planes is not None:
        # The core reads the Alpha from the texture's alpha plane (1 without one).
        c.alpha_planes.add(texture, node.image, c.owner, c.warn)
    color, alpha = c.emit('IMAGE', None, None, texture, c._in(node, 'Vector', groups, 'UV'))
    return color if output.name == 'Color' else alpha


def _tex_coord(c, node, output, groups):
    if output.name == 'UV':
        return c.coordinates('UV', '')
    if output.name == 'Generated':
        return c.coordinates('GENERATED')
    if output.name == 'Object' and node.object is None:
        return c.coordinates('OBJECT')
    raise Unsupported(f"output {output.name}" + (" of another object" if output.name == 'Object'
                                                 else ""))


def _uv_map(c, node, output, groups):
    if getattr(node, "from_instancer", False):
        raise Unsupported("UVs from the instancer")
    return c.coordinates('UV', node.uv_map)


def _attribute(c, node, output, groups):
    if node.bl_idname == 'ShaderNodeAttribute':
        if node.attribute_type != 'GEOMETRY' or output.name not in ('Color', 'Vector'):
            raise Unsupported(f"{node.attribute_type.lower()} attribute output {output.name}")
        name = node.attribute_name
    else:
        if output.name != 'Color':
            raise Unsupported(f"output {output.name}")
        name = node.layer_name
    if c.attribute is not None and c.attribute != name:
        raise Unsupported("a second colour attribute in one material")
    c.attribute = name
    return c.emit('ATTRIBUTE', None)


def _mapping(c, node, output, groups):
    types = _OPS['MAPPING'][2]
    return c.emit('MAPPING', None, types.index(node.vector_type), c._in(node, 'Vector', groups),
                  c._in(node, 'Location', groups), c._in(node, 'Rotation', groups),
                  c._in(node, 'Scale', groups))


def _blend(node):
    blends = _OPS['MIX_COLOR'][2]
    if node.blend_type not in blends:
        raise Unsupported(f"blend mode {node.blend_type}")
    return blends.index(node.blend_type)


def _mix_rgb(c, node, output, groups):
    # The 3.x node clamps its factor always (Cycles' svm_mix_clamped_factor), and its result
    # with Clamp.
    return c.emit('MIX_COLOR', None, _blend(node), 1, int(node.use_clamp),
                  c._in(node, 'Fac', groups), c._in(node, 'Color1', groups),
                  c._in(node, 'Color2', groups))


def _mix(c, node, output, groups):
    fac, a, b, _ = (_MIX_SOCKETS[node.data_type] if node.data_type in _MIX_SOCKETS
                    else (None,) * 4)
    if fac is None:
        raise Unsupported(f"data type {node.data_type}")
    get = lambda ident: c.input(c._by_identifier(node.inputs, ident), groups)  # noqa: E731
    clamp = int(node.clamp_factor)
    if node.data_type == 'FLOAT':
        return c.emit('MIX_FLOAT', None, clamp, get(fac), get(a), get(b))
    if node.data_type == 'VECTOR':
        if node.factor_mode == 'NON_UNIFORM':
            return c.emit('MIX_VECTOR_NU', None, clamp, get(fac), get(a), get(b))
        return c.emit('MIX_VECTOR', None, clamp, get('Factor_Float'), get(a), get(b))
    return c.emit('MIX_COLOR', None, _blend(node), clamp, int(node.clamp_result), get(fac),
                  get(a), get(b))


def _hsv(c, node, output, groups):
    return c.emit('HSV', None, *(c._in(node, n, groups) for n in ('Hue', 'Saturation', 'Value',
                                                                  'Fac', 'Color')))


def _ramp(c, node, output, groups):
    ramp = node.color_ramp
    table = np.array([tuple(ramp.evaluate(i / (_TABLE - 1))) for i in range(_TABLE)])
    color, alpha = c.emit('RAMP', None, None, c._in(node, 'Fac', groups),
                          int(ramp.interpolation != 'CONSTANT'), table)
    return color if output.name == 'Color' else alpha


def _curves(c, node, output, groups):
    mapping = node.mapping
    mapping.initialize()
    curves = list(mapping.curves)  # R, G, B, then C (the combined curve)
    if len(curves) < 4:
        raise Unsupported("not an RGB curve mapping")
    lo = min(curve.points[0].location[0] for curve in curves)
    hi = max(curve.points[-1].location[0] for curve in curves)
    table = np.zeros((_TABLE, 4))
    for i in range(_TABLE):
        t = lo + (hi - lo) * i / (_TABLE - 1)
        for k in range(3):
            table[i, k] = mapping.evaluate(curves[3], mapping.evaluate(curves[k], t))
    return c.emit('CURVES', None, c._in(node, 'Fac', groups), c._in(node, 'Color', groups),
                  lo, hi, int(mapping.extend == 'EXTRAPOLATED'), table)


def _invert(c, node, output, groups):
    return c.emit('INVERT', None, c._in(node, 'Fac', groups), c._in(node, 'Color', groups))


def _gamma(c, node, output, groups):
    return c.emit('GAMMA', None, c._in(node, 'Color', groups), c._in(node, 'Gamma', groups))


def _bright(c, node, output, groups):
    return c.emit('BRIGHT_CONTRAST', None, c._in(node, 'Color', groups),
                  c._in(node, 'Bright', groups), c._in(node, 'Contrast', groups))


def _math(c, node, output, groups):
    ops = _OPS['MATH'][2]
    if node.operation not in ops:
        raise Unsupported(f"operation {node.operation}")
    a, b, d = (c.input(node.inputs[i], groups) for i in range(3))
    return c.emit('MATH', None, ops.index(node.operation), int(node.use_clamp), a, b, d)


def _vector_math(c, node, output, groups):
    ops = _OPS['VECTOR_MATH'][2]
    if node.operation not in ops:
        raise Unsupported(f"operation {node.operation}")
    a, b, d = (c.input(node.inputs[i], groups) for i in range(3))
    scale = c.input(node.inputs[3], groups)  # 'Scale' (a name some versions share)
    vector, value = c.emit('VECTOR_MATH', None, None, ops.index(node.operation), a, b, d, scale)
    return vector if output.name == 'Vector' else value


def _conversion(node, kinds, modes):
    """The CONVERT enum index a separate or combine node needs (None: plain components)."""
    conversion = kinds[node.bl_idname]
    if conversion == 'mode':
        if node.mode not in modes:
            raise Unsupported(f"mode {node.mode}")
        conversion = modes[node.mode]
    return None if conversion is None else _OPS['CONVERT'][2].index(conversion)


def _separate(c, node, output, groups):
    conversion = _conversion(node, _SEPARATE, _MODE_FROM_RGB)
    val = c.convert(c.input(node.inputs[0], groups), 'v')
    if conversion is not None:
        val = c.emit('CONVERT', None, conversion, val)
    return ('f', val[1] + _out_index(node, output))


def _combine(c, node, output, groups):
    conversion = _conversion(node, _COMBINE, _MODE_TO_RGB)
    val = c.emit('COMBINE', None, *(c.input(node.inputs[i], groups) for i in range(3)))
    return val if conversion is None else c.emit('CONVERT', None, conversion, val)


def _checker(c, node, output, groups):
    color, fac = c.emit('CHECKER', None, None, c._in(node, 'Vector', groups, 'GENERATED'),
                        c._in(node, 'Color1', groups), c._in(node, 'Color2', groups),
                        c._in(node, 'Scale', groups))
    return color if output.name == 'Color' else fac


def _gradient(c, node, output, groups):
    types = _OPS['GRADIENT'][2]
    fac = c.emit('GRADIENT', None, types.index(node.gradient_type),
                 c._in(node, 'Vector', groups, 'GENERATED'))
    return fac if output.name == 'Fac' else c.emit('SPLAT', None, fac)


_NODES = {
    'ShaderNodeRGB': _rgb, 'ShaderNodeValue': _value, 'ShaderNodeTexImage': _image,
    'ShaderNodeTexCoord': _tex_coord, 'ShaderNodeUVMap': _uv_map,
    'ShaderNodeAttribute': _attribute, 'ShaderNodeVertexColor': _attribute,
    'ShaderNodeMapping': _mapping, 'ShaderNodeMixRGB': _mix_rgb, 'ShaderNodeMix': _mix,
    'ShaderNodeHueSaturation': _hsv, 'ShaderNodeValToRGB': _ramp, 'ShaderNodeRGBCurve': _curves,
    'ShaderNodeInvert': _invert, 'ShaderNodeGamma': _gamma, 'ShaderNodeBrightContrast': _bright,
    'ShaderNodeMath': _math, 'ShaderNodeVectorMath': _vector_math,
    'ShaderNodeTexChecker': _checker, 'ShaderNodeTexGradient': _gradient,
    **{kind: _separate for kind in _SEPARATE}, **{kind: _combine for kind in _COMBINE},
}
