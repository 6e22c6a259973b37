"""Properties-editor panels for the RSM engine, laid out like Cycles' (4.5).

Our own panels cover render settings, lights, material and world surfaces; Blender's generic
panels (output, format, dimensions, object, physics, ...) are shown for RSM too by adding 'RSM'
to their COMPAT_ENGINES, which is undone on unregister.
"""

import bpy
from bpy.types import Panel

from . import presets

ENGINE = 'RSM'

# Generic panels (those for 'BLENDER_RENDER') that do not apply to RSM or that our own panels
# replace: texture previews (RSM renders material and light previews, not texture ones),
# Blender's light panels (ours draw what RSM uses; the spot shape panel hangs below EEVEE's
# light panel) and the old falloff curve.
_EXCLUDED_PANELS = frozenset({
    'DATA_PT_area', 'DATA_PT_falloff_curve', 'DATA_PT_light', 'DATA_PT_spot',
    'NODE_DATA_PT_light', 'NODE_DATA_PT_spot', 'TEXTURE_PT_preview',
})
# EEVEE panels that are engine-neutral: the material slot list and the material preview.
_EXTRA_PANELS = frozenset({'EEVEE_MATERIAL_PT_context_material', 'MATERIAL_PT_preview'})


class RSMButtonsPanel:
    bl_space_type = 'PROPERTIES'
    bl_region_type = 'WINDOW'
    bl_context = "render"
    COMPAT_ENGINES = {ENGINE}

    @classmethod
    def poll(cls, context):
        return context.engine in cls.COMPAT_ENGINES


def _split(layout):
    layout.use_property_split = True
    layout.use_property_decorate = False
    return layout


# Render properties ---------------------------------------------------------------------------
# Cycles' order and nesting: Sampling, Light Paths (> Indirect here, where Cycles has Max
# Bounces), Film, Performance (> Threads); RSM adds Shadows, which Cycles has no use for.

class RSM_RENDER_PT_sampling(RSMButtonsPanel, Panel):
    bl_label = "Sampling"

    def draw(self, context):
        rsm = context.scene.rsm
        layout = _split(self.layout)
        col = layout.column()
        col.prop(rsm, "preset")
        if rsm.preset != presets.CUSTOM:
            preset = presets.by_id(rsm.preset)
            w, h = presets.DOC.get("resolution", ("?", "?"))
            box = col.column(align=True)
            box.label(text=f"{preset['time_s']:.2f} s, {100 * preset['rel_rmse']:.1f} % "
                           "from Cycles", icon='INFO')
            box.label(text=f"on the Cornell box at {w} x {h}")
        layout.prop(rsm, "aa_samples")
        layout.prop(rsm, "seed")


class RSM_RENDER_PT_light_paths(RSMButtonsPanel, Panel):
    bl_label = "Light Paths"

    def draw(self, context):
        # Emissive meshes light the scene as lights do: their samples sit with the paths.
        _split(self.layout).prop(context.scene.rsm, "emitter_samples")


class RSM_RENDER_PT_indirect(RSMButtonsPanel, Panel):
    bl_label = "Indirect"
    bl_parent_id = "RSM_RENDER_PT_light_paths"

    def draw_header(self, context):
        self.layout.prop(context.scene.rsm, "indirect", text="")

    def draw(self, context):
        rsm = context.scene.rsm
        layout = _split(self.layout)
        layout.active = rsm.indirect
        col = layout.column(align=True)
        col.prop(rsm, "bounces")
        sub = col.column(align=True)
        sub.active = rsm.bounces > 1
        sub.prop(rsm, "bounce_points", text="Points")
        col = layout.column(align=True)
        col.prop(rsm, "samples")
        col.prop(rsm, "radius")
        layout.prop(rsm, "map_size")
        layout.prop(rsm, "weighting")
        col = layout.column(align=True)
        col.prop(rsm, "visibility")
        sub = col.column(align=True)
        sub.active = rsm.visibility == 'SAMPLED'
        sub.prop(rsm, "visibility_rays", text="Rays")


class RSM_RENDER_PT_interpolation(RSMButtonsPanel, Panel):
    bl_label = "Interpolation"
    bl_parent_id = "RSM_RENDER_PT_indirect"

    def draw_header(self, context):
        rsm = context.scene.rsm
        self.layout.active = rsm.indirect
        self.layout.prop(rsm, "interpolation", text="")

    def draw(self, context):
        rsm = context.scene.rsm
        layout = _split(self.layout)
        layout.active = rsm.indirect and rsm.interpolation
        layout.prop(rsm, "interp_step")


class RSM_RENDER_PT_shadows(RSMButtonsPanel, Panel):
    bl_label = "Shadows"

    def draw(self, context):
        _split(self.layout).prop(context.scene.rsm, "shadow_map_size")


class RSM_RENDER_PT_film(RSMButtonsPanel, Panel):
    bl_label = "Film"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        _split(self.layout).prop(context.scene.render, "film_transparent", text="Transparent")


class RSM_RENDER_PT_performance(RSMButtonsPanel, Panel):
    bl_label = "Performance"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        pass


class RSM_RENDER_PT_performance_threads(RSMButtonsPanel, Panel):
    bl_label = "Threads"
    bl_parent_id = "RSM_RENDER_PT_performance"

    def draw(self, context):
        render = context.scene.render
        col = _split(self.layout).column()
        col.prop(render, "threads_mode")
        sub = col.column(align=True)
        sub.enabled = render.threads_mode == 'FIXED'
        sub.prop(render, "threads")


# Light, material and world -------------------------------------------------------------------
# Cycles 4.5's light panels: Light, its Beam Shape, and Settings (closed) with Cast Shadow,
# where RSM puts its per-light reflective shadow map.

class RSM_LIGHT_PT_light(RSMButtonsPanel, Panel):
    bl_label = "Light"
    bl_context = "data"

    @classmethod
    def poll(cls, context):
        return context.light and super().poll(context)

    def draw(self, context):
        layout = self.layout
        light = context.light
        layout.row().prop(light, "type", expand=True)
        _split(layout)

        col = layout.column()
        if hasattr(light, "use_temperature"):  # Blender 4.5 and later
            row = col.row(heading="Temperature", align=True)
            row.prop(light, "use_temperature", text="")
            sub = row.row(align=True)
            sub.active = light.use_temperature
            sub.prop(light, "temperature", text="")
            col.prop(light, "color", text="Tint" if light.use_temperature else "Color")
        else:
            col.prop(light, "color")

        col = layout.column()
        col.prop(light, "energy")
        for name in ("exposure", "normalize"):  # Blender 4.x
            if hasattr(light, name):
                col.prop(light, name)

        col = layout.column()
        if light.type in {'POINT', 'SPOT'}:
            col.prop(light, "shadow_soft_size", text="Radius")
        elif light.type == 'SUN':
            col.prop(light, "angle")
        elif light.type == 'AREA':
            col.prop(light, "shape")
            sub = col.column(align=True)
            if light.shape in {'SQUARE', 'DISK'}:
                sub.prop(light, "size")
            else:
                sub.prop(light, "size", text="Size X")
                sub.prop(light, "size_y", text="Y")


class RSM_LIGHT_PT_beam_shape(RSMButtonsPanel, Panel):
    bl_label = "Beam Shape"
    bl_context = "data"
    bl_parent_id = "RSM_LIGHT_PT_light"

    @classmethod
    def poll(cls, context):
        return context.light and context.light.type == 'SPOT' and super().poll(context)

    def draw(self, context):
        light = context.light
        col = _split(self.layout).column()
        col.prop(light, "spot_size", text="Spot Size")
        col.prop(light, "spot_blend", text="Blend", slider=True)
        col.prop(light, "show_cone")


class RSM_LIGHT_PT_settings(RSMButtonsPanel, Panel):
    bl_label = "Settings"
    bl_context = "data"
    bl_options = {'DEFAULT_CLOSED'}

    @classmethod
    def poll(cls, context):
        return context.light and super().poll(context)

    def draw(self, context):
        light = context.light
        layout = _split(self.layout)
        layout.prop(light, "use_shadow", text="Cast Shadow")
        col = layout.column()
        col.active = context.scene.rsm.indirect
        col.prop(light.rsm, "use_rsm")
        sub = col.column()
        sub.active = light.rsm.use_rsm
        sub.prop(light.rsm, "map_size")


def _draw_node_surface(layout, id_data, fallback_property):
    """The node view of the shader that feeds the Cycles output's Surface, as Cycles draws it."""
    if not id_data.use_nodes or id_data.node_tree is None:
        layout.prop(id_data, "use_nodes", icon='NODETREE')
        _split(layout).prop(id_data, fallback_property)
        return
    tree = id_data.node_tree
    output = tree.get_output_node('CYCLES')
    if output is None:
        layout.label(text="No output node")
        return
    surface = output.inputs.get("Surface")
    if surface is None:
        layout.label(text="Incompatible output node")
        return
    layout.use_property_split = True
    layout.template_node_view(tree, output, surface)


class RSM_MATERIAL_PT_surface(RSMButtonsPanel, Panel):
    bl_label = "Surface"
    bl_context = "material"

    @classmethod
    def poll(cls, context):
        material = context.material
        return (material is not None and not material.grease_pencil
                and super().poll(context))

    def draw(self, context):
        _draw_node_surface(self.layout, context.material, "diffuse_color")


class RSM_WORLD_PT_surface(RSMButtonsPanel, Panel):
    bl_label = "Surface"
    bl_context = "world"

    @classmethod
    def poll(cls, context):
        return context.world is not None and super().poll(context)

    def draw(self, context):
        _draw_node_surface(self.layout, context.world, "color")


class RSM_WORLD_PT_settings(RSMButtonsPanel, Panel):
    """The world's light on the scene: how many rays find its shadows (scene.rsm, as Cycles
    keeps its world sampling settings in this panel)."""
    bl_label = "Settings"
    bl_context = "world"
    bl_options = {'DEFAULT_CLOSED'}

    @classmethod
    def poll(cls, context):
        return context.world is not None and super().poll(context)

    def draw(self, context):
        _split(self.layout).prop(context.scene.rsm, "world_samples")


# View layer properties ------------------------------------------------------------------------

class RSM_VIEWLAYER_PT_passes(RSMButtonsPanel, Panel):
    """The passes RSM writes (engine.PASSES), under the view layer flags Cycles uses."""
    bl_label = "Passes"
    bl_context = "view_layer"

    def draw(self, context):
        pass


class RSM_VIEWLAYER_PT_passes_data(RSMButtonsPanel, Panel):
    bl_label = "Data"
    bl_context = "view_layer"
    bl_parent_id = "RSM_VIEWLAYER_PT_passes"

    def draw(self, context):
        col = _split(self.layout).column(heading="Include", align=True)
        view_layer = context.view_layer
        col.prop(view_layer, "use_pass_combined")
        col.prop(view_layer, "use_pass_z")
        col.prop(view_layer, "use_pass_normal")


class RSM_VIEWLAYER_PT_passes_light(RSMButtonsPanel, Panel):
    bl_label = "Light"
    bl_context = "view_layer"
    bl_parent_id = "RSM_VIEWLAYER_PT_passes"

    def draw(self, context):
        layout = _split(self.layout)
        view_layer = context.view_layer
        col = layout.column(heading="Diffuse", align=True)
        col.prop(view_layer, "use_pass_diffuse_direct", text="Direct")
        col.prop(view_layer, "use_pass_diffuse_indirect", text="Indirect")
        col.prop(view_layer, "use_pass_diffuse_color", text="Color")
        col = layout.column(heading="Glossy", align=True)
        col.prop(view_layer, "use_pass_glossy_direct", text="Direct")
        col.prop(view_layer, "use_pass_glossy_color", text="Color")
        col = layout.column(heading="Other", align=True)
        col.prop(view_layer, "use_pass_emit", text="Emission")
        col.prop(view_layer, "use_pass_shadow")


classes = (
    RSM_RENDER_PT_sampling,
    RSM_RENDER_PT_light_paths,
    RSM_RENDER_PT_indirect,
    RSM_RENDER_PT_interpolation,
    RSM_RENDER_PT_shadows,
    RSM_RENDER_PT_film,
    RSM_RENDER_PT_performance,
    RSM_RENDER_PT_performance_threads,
    RSM_LIGHT_PT_light,
    RSM_LIGHT_PT_beam_shape,
    RSM_LIGHT_PT_settings,
    RSM_MATERIAL_PT_surface,
    RSM_WORLD_PT_surface,
    RSM_WORLD_PT_settings,
    RSM_VIEWLAYER_PT_passes,
    RSM_VIEWLAYER_PT_passes_data,
    RSM_VIEWLAYER_PT_passes_light,
)

# Blender panels we added ENGINE to, so that unregister removes it from exactly those.
_extended_panels = []


def _generic_panels():
    for panel in bpy.types.Panel.__subclasses__():
        engines = getattr(panel, "COMPAT_ENGINES", None)
        if not isinstance(engines, set) or panel.__name__ in _EXCLUDED_PANELS:
            continue
        if 'BLENDER_RENDER' in engines or panel.__name__ in _EXTRA_PANELS:
            yield panel


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    for panel in _generic_panels():
        if ENGINE not in panel.COMPAT_ENGINES:
            panel.COMPAT_ENGINES.add(ENGINE)
            _extended_panels.append(panel)


def unregister():
    while _extended_panels:
        _extended_panels.pop().COMPAT_ENGINES.discard(ENGINE)
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
