"""The RSM render engine as Blender sees it: export, render with the C core, hand back pixels."""

import time
import traceback

import bpy
import numpy as np

from . import core, export, props, viewport

# At most this many distinct export warnings are reported one by one; the rest are counted.
MAX_REPORTED_WARNINGS = 20

# Core stages as the stats line lists them (key in result['stats'], label in the stats line);
# the world's and the emitters' run before the bounces, which their light seeds.
_CORE_STAGES = (("time_raster", "Raster"), ("time_shadow", "Shadow"), ("time_rsm", "RSM"),
                ("time_rays", "Rays"), ("time_bounces", "Bounces"), ("time_gather", "Gather"),
                ("time_interp", "Interpolation"), ("time_world", "World"),
                ("time_emitters", "Emitters"), ("time_shade", "Shade"))


# The wall times of the last F12 render's parts, for benchmarks (bench/perf.py): export, the
# core's render call, hand-back, each in seconds, the triangles exported, the core's stats, and
# its render plan with each light's name (compare.py reports what was skipped).
last_timing = {}
# The distinct export warnings of the last render that was not a preview (compare.py).
last_warnings = []


def bounced(stats):
    """Whose light the bounces carried, for the stats line: ': lights, world, emitters'."""
    who = [name for name, present in (("lights", stats.get("bounce_lights")),
                                      ("world", stats.get("bounce_world")),
                                      ("emitters", stats.get("bounce_emitters"))) if present]
    return ": " + ", ".join(who) if who else ""


def stats_line(export_time, stats, handback_time):
    """One line of stage times, e.g. 'Export 0.01s | Raster 0.05s | ... | Hand-back 0.00s'."""
    parts = [f"Export {export_time:.2f}s"]
    for key, label in _CORE_STAGES:
        if key in stats:
            part = f"{label} {stats[key]:.2f}s"
            if key == "time_interp" and "interpolated_share" in stats:
                part += f" ({100.0 * stats['interpolated_share']:.0f}% interpolated"
                if stats.get("plan_interpolation") and "plan_grid_step" in stats:
                    part += f", grid {stats['plan_grid_step']} px"
                part += ")"
            if key == "time_bounces" and stats.get("bounces", 0) > 0:
                part += f" ({stats['bounces']} ran{bounced(stats)})"
            parts.append(part)
    parts.append(f"Hand-back {handback_time:.2f}s")
    return " | ".join(parts)


# Shape of the pixel array rect.foreach_set() takes: (w*h, 4) in Blender 3.4 (a flat array is
# refused), flat in 4.5 (a (w*h, 4) array is refused). Versions between are tried both ways.
_RECT_TAKES_ROWS = bpy.app.version < (4, 0, 0)


def _set_rect(rect, pixels):
    """Copy (w*h, 4) C-contiguous float32 pixels, rows bottom to top, into a pass's rect."""
    first, second = (pixels, pixels.reshape(-1)) if _RECT_TAKES_ROWS else (pixels.reshape(-1),
                                                                          pixels)
    try:
        rect.foreach_set(first)
    except TypeError:  # refused before anything was copied: the other shape
        rect.foreach_set(second)


# Render passes beside Combined, as Cycles names them and lays them out:
# (pass name, channels, channel ids, type, the view layer's flag that turns it on).
# Cycles' light passes hold the light with the surface colour divided out, so that
# Combined = DiffCol * (DiffDir + DiffInd) + GlossCol * GlossDir + Emit (+ the background,
# which no pass holds; RSM has no Glossy Indirect: it renders no reflections of surfaces).
# Cycles has no Shadow pass since 3.0; the view layer's use_pass_shadow flag is EEVEE's, whose
# Shadow pass (RGB) is what is written here: the unshadowed fraction of the direct light.
PASSES = (
    ("DiffDir", 3, "RGB", 'COLOR', "use_pass_diffuse_direct"),
    ("DiffInd", 3, "RGB", 'COLOR', "use_pass_diffuse_indirect"),
    ("DiffCol", 3, "RGB", 'COLOR', "use_pass_diffuse_color"),
    ("GlossDir", 3, "RGB", 'COLOR', "use_pass_glossy_direct"),
    ("GlossCol", 3, "RGB", 'COLOR', "use_pass_glossy_color"),
    ("Emit", 3, "RGB", 'COLOR', "use_pass_emit"),
    ("Normal", 3, "XYZ", 'VECTOR', "use_pass_normal"),
    ("Depth", 1, "Z", 'VALUE', "use_pass_z"),
    ("Shadow", 3, "RGB", 'COLOR', "use_pass_shadow"),
)

# The core's output planes each pass is made of.
_PASS_PLANES = {"DiffDir": ("direct", "albedo"), "DiffInd": ("indirect", "albedo"),
                "DiffCol": ("albedo",), "GlossDir": ("glossy_direct", "glossy_color"),
                "GlossCol": ("glossy_color",), "Emit": ("emission",), "Normal": ("normal",),
                "Depth": ("depth",), "Shadow": ("shadow",)}


def enabled_passes(view_layer):
    """The PASSES rows whose flag is on in a view layer."""
    return [row for row in PASSES if getattr(view_layer, row[4], False)]


def _divide_color(light, color):
    """Light with the surface colour divided out (Cycles: 0 where the colour is 0)."""
    out = np.zeros_like(light)
    np.divide(light, color, out=out, where=color > 0.0)
    return out


def pass_pixels(name, planes):
    """(w*h, channels) float32 pixels of a pass, rows bottom to top, from the core's planes."""
    if name == "DiffDir":
        data = _divide_color(planes["direct"], planes["albedo"])
    elif name == "DiffInd":
        data = _divide_color(planes["indirect"], planes["albedo"])
    elif name == "DiffCol":
        data = planes["albedo"]
    elif name == "GlossDir":
        data = _divide_color(planes["glossy_direct"], planes["glossy_color"])
    elif name == "GlossCol":
        data = planes["glossy_color"]
    elif name == "Emit":
        data = planes["emission"]
    elif name == "Normal":
        data = planes["normal"]
    elif name == "Depth":
        data = planes["depth"][..., None]
    elif name == "Shadow":
        data = np.repeat(planes["shadow"][..., None], 3, axis=-1)
    else:
        raise KeyError(name)
    return np.ascontiguousarray(data.reshape(-1, data.shape[-1]), dtype=np.float32)


def _crop_to_border(render, settings, camera):
    """Render only the render border: Blender's result then holds just those pixels.

    The image plane shrinks to the border's pixels, so each pixel keeps the position on the
    plane it has in the full frame.
    """
    width, height = settings["width"], settings["height"]
    x0, y0, x1, y1 = props.border_region(render, width, height)
    if (x0, y0, x1, y1) == (0, 0, width, height):
        return
    left, right, bottom, top = camera["plane"]
    camera["plane"] = (left + (right - left) * x0 / width, left + (right - left) * x1 / width,
                       bottom + (top - bottom) * y0 / height, bottom + (top - bottom) * y1 / height)
    settings["width"], settings["height"] = x1 - x0, y1 - y0


# A preview (material sphere, light, world thumbnails) is small and redrawn on every edit:
# fewer camera samples and smaller maps (a 128 x 128 preview is rendered in Blender 3.4 by
# tests/test_passes.py::test_material_preview).
PREVIEW_SETTINGS = {"aa_samples": 4, "map_size": 64, "shadow_map_size": 512, "samples": 100}


def preview_settings(settings):
    """The settings a preview renders with: the scene's, capped at PREVIEW_SETTINGS."""
    return {key: min(settings[key], value) for key, value in PREVIEW_SETTINGS.items()}


def plan_summary(plan):
    """'Lights: 3 direct, 2 shadowed, 1 bounce (1 skipped)' from the core's render plan, and
    ', 397 by ray' for the many lights sampled from the light tree (csrc/rsm_many_lights.h)."""
    by_ray = sum(1 for p in plan if p.get("by_ray"))
    direct = sum(1 for p in plan if p["direct"] and not p.get("by_ray"))
    shadowed = sum(1 for p in plan if p["shadow_views"])
    bounce = sum(1 for p in plan if p["gather"])
    skipped = sum(1 for p in plan if not p["direct"] and not p["gather"] and not p.get("by_ray"))
    return (f"Lights: {direct} direct, {shadowed} shadowed, {bounce} bounce"
            + (f", {by_ray} by ray" if by_ray else "")
            + (f" ({skipped} skipped)" if skipped else ""))


class RSMRenderEngine(bpy.types.RenderEngine):
    bl_idname = "RSM"
    bl_label = "RSM"
    # Material, light and world previews in the Properties editor render with RSM.
    bl_use_preview = True
    # Read the Cycles/EEVEE shader nodes (Diffuse, Principled, Emission) of materials.
    bl_use_shading_nodes_custom = False
    # Material Preview in the viewport draws with EEVEE, the closest look to ours.
    bl_use_eevee_viewport = True

    def update_render_passes(self, scene=None, renderlayer=None):
        """The passes of a view layer, for the compositor's Render Layers node and for EXR."""
        self.register_pass(scene, renderlayer, "Combined", 4, "RGBA", 'COLOR')
        for name, channels, chan_id, kind, _flag in enabled_passes(renderlayer):
            self.register_pass(scene, renderlayer, name, channels, chan_id, kind)

    def render(self, depsgraph):
        # Blender must survive anything that happens here: every failure becomes a report.
        warnings = {}  # insertion-ordered set of distinct messages
        try:
            self._render(depsgraph, lambda message: warnings.setdefault(str(message)))
        except core.Cancelled:
            pass
        except (export.ExportError, ValueError, MemoryError) as error:
            self._fail(str(error) or type(error).__name__)
        except Exception as error:  # a bug of ours: keep Blender alive and say where
            traceback.print_exc()
            self._fail(f"RSM internal error: {type(error).__name__}: {error}")
        finally:
            # A preview's scene is Blender's, not the user's: what RSM renders differently there
            # (its procedural checker floor, say) is no news to the user.
            if not self.is_preview:
                last_warnings[:] = list(warnings)
                self._report_warnings(list(warnings))

    def _render(self, depsgraph, warn):
        scene = depsgraph.scene_eval
        start = time.perf_counter()
        self.update_stats("", "Exporting scene")
        settings = props.settings_from_scene(scene)
        if self.is_preview:
            settings.update(preview_settings(settings))
        view_layer = depsgraph.view_layer
        passes = [] if self.is_preview else enabled_passes(view_layer)
        # What this render may use is what the machine can still give, measured before the
        # export allocates its arrays (the core's estimate counts them), less what the hand-back
        # to Blender will take. Linux overcommits: a render that does not fit would be ended by
        # the out-of-memory killer with Blender and the user's unsaved work, so it is refused
        # here, before the export, and again by the core once the scene's size is known.
        available = core.available_memory()
        if available > 0:
            handback = core.handback_bytes(settings["width"], settings["height"],
                                           [row[1] for row in passes])
            settings["memory_limit"] = max(available - handback, 1.0)
        core.check_settings(settings)
        scene_dict = export.export_scene(depsgraph, warn, camera=self.camera_override,
                                         test_break=self.test_break)
        _crop_to_border(scene.render, settings, scene_dict["camera"])
        export_time = time.perf_counter() - start
        self.update_stats("", f"Export {export_time:.2f}s | Rendering")

        def progress(fraction):
            self.update_progress(fraction)
            return self.test_break()

        outputs = ["combined"]
        for name, *_ in passes:
            outputs += [plane for plane in _PASS_PLANES[name] if plane not in outputs]
        core_start = time.perf_counter()
        result = core.render(scene_dict, settings, progress=progress, outputs=outputs)
        core_time = time.perf_counter() - core_start
        combined = result["combined"]

        start = time.perf_counter()
        height, width = combined.shape[:2]
        pixels = {"Combined": np.ascontiguousarray(combined.reshape(-1, 4), dtype=np.float32)}
        for name, *_ in passes:
            pixels[name] = pass_pixels(name, result)
        render_result = self.begin_result(0, 0, width, height, layer=view_layer.name)
        mismatch = None
        try:
            # A Python exception before end_result has crashed Blender 3.4: none may leave here
            # without end_result, and none is raised on purpose before it.
            layer_passes = render_result.layers[0].passes
            for name, data in pixels.items():
                render_pass = layer_passes.get(name)
                if render_pass is None:
                    continue  # not in this result (e.g. a preview or a pass turned off)
                rect = render_pass.rect
                if len(rect) == width * height:
                    _set_rect(rect, data)
                else:
                    mismatch = len(rect)
        finally:
            self.end_result(render_result)
        if mismatch is not None:
            raise ValueError(f"Blender's render result has {mismatch} pixels where the image "
                             f"has {width}x{height}")
        handback_time = time.perf_counter() - start
        last_timing.clear()
        last_timing.update(export=export_time, core=core_time, handback=handback_time,
                           triangles=len(scene_dict["triangles"]), stats=dict(result["stats"]),
                           plan=[dict(entry, light=name) for name, entry in
                                 zip(scene_dict["light_names"], result["plan"])])
        self.update_progress(1.0)
        self.update_stats("", stats_line(export_time, result["stats"], handback_time)
                          + " | " + plan_summary(result["plan"]))
        # What the render plan skipped, and why: one line per light that had something skipped;
        # the many lights by ray in one line for all of them.
        for name, entry in zip([] if self.is_preview else scene_dict["light_names"],
                               result["plan"]):
            if entry["reason"] and not entry.get("by_ray"):
                self.report({'INFO'}, f"RSM light '{name}': {entry['reason']}")
        if not self.is_preview and result["stats"].get("lights_by_ray"):
            self.report({'INFO'}, f"RSM lights: {result['stats']['lights_summary']}")
        if not self.is_preview and result["stats"].get("bounce_reason"):
            self.report({'INFO'}, f"RSM bounces: {result['stats']['bounce_reason']}")
        # The world's light: what of it the plan left out (a closed room, too faint), for a
        # world that is not black (a black one is left out without a word).
        if not self.is_preview and result["stats"].get("world_reason") and \
                max(scene_dict.get("world", (0.0,))) > 0.0:
            self.report({'INFO'}, f"RSM world: {result['stats']['world_reason']}")
        if not self.is_preview and result["stats"].get("plan_emitters") is False and \
                result["stats"].get("plan_emission"):
            self.report({'INFO'}, f"RSM emitters: {result['stats']['emit_reason']}")

    def view_update(self, context, depsgraph):
        viewport.view_update(self, context, depsgraph)

    def view_draw(self, context, depsgraph):
        viewport.view_draw(self, context, depsgraph)

    def _fail(self, message):
        # The ERROR report fails the render job (no image is written). error_set only adds the
        # message to the image editor, and Blender reports it once more, so it is left out in
        # background renders where there is no image editor and it would print twice.
        self.report({'ERROR'}, message)
        error_set = getattr(self, "error_set", None)
        if error_set is not None and not bpy.app.background:
            error_set(message)

    def _report_warnings(self, messages):
        for message in messages[:MAX_REPORTED_WARNINGS]:
            self.report({'WARNING'}, message)
        if len(messages) > MAX_REPORTED_WARNINGS:
            self.report({'WARNING'}, f"... and {len(messages) - MAX_REPORTED_WARNINGS} more "
                                     "RSM warnings")


def register():
    bpy.utils.register_class(RSMRenderEngine)


def unregister():
    bpy.utils.unregister_class(RSMRenderEngine)
