"""Headless checks of the addon's panels and settings, inside either Blender:

    python tests/blender/ui_check.py                        (the bpy module)
    blender -b --factory-startup --python-exit-code 3 --python tests/blender/ui_check.py

Blender draws no panel without a window, so each panel's ``draw`` (and ``draw_header``) is
called with a stub layout that checks every call against Blender's own UILayout RNA: the
function exists, its keywords are its parameters, an enum argument (an icon) is one of its
items, ``prop`` names a property the data has, and an attribute set on the layout is one
UILayout has. The panels are drawn for every light type and area shape, a material and a world
with and without nodes, and indirect light on and off. Then: every panel class is registered
with a registered parent; each quality preset sets exactly its settings in presets.json and
reads back as itself, and a changed setting reads as Custom; the per-light RSM settings reach
the exported light row; Blender's thread setting reaches the core's settings.

Prints 'UI CHECK OK ...' and exits 0, or prints each failure and exits 1 (3: an exception).
"""

import os
import sys
import traceback
from types import SimpleNamespace

import bpy

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(REPO, "addon"))

FAILURES = []


def fail(message):
    if message in FAILURES:  # the same fault drawn for another context
        return
    FAILURES.append(message)
    print(f"FAIL: {message}", flush=True)


_FUNCTIONS = bpy.types.UILayout.bl_rna.functions
_PROPERTIES = bpy.types.UILayout.bl_rna.properties


class StubLayout:
    """Stands in for bpy.types.UILayout; records calls, checks each against the RNA."""

    def __init__(self, where, calls):
        object.__setattr__(self, "_where", where)
        object.__setattr__(self, "_calls", calls)

    def __setattr__(self, name, value):
        if name not in _PROPERTIES:
            fail(f"{self._where}: sets layout.{name}, which UILayout does not have")
        object.__setattr__(self, name, value)

    def __getattr__(self, name):
        if name in _PROPERTIES:  # read before being set: UILayout's default
            return None
        function = _FUNCTIONS.get(name)
        if function is None:
            fail(f"{self._where}: calls layout.{name}(), which UILayout does not have")
            return lambda *a, **k: StubLayout(self._where, self._calls)
        return lambda *args, **kwargs: self._call(name, function, args, kwargs)

    def _call(self, name, function, args, kwargs):
        where = f"{self._where}: layout.{name}"
        params = [p for p in function.parameters if not p.is_output]
        if len(args) > len(params):
            fail(f"{where}() takes {len(params)} arguments, got {len(args)}")
        given = dict(zip((p.identifier for p in params), args))
        for key, value in kwargs.items():
            if key in given:
                fail(f"{where}(): {key} given twice")
            given[key] = value
        by_name = {p.identifier: p for p in params}
        for key, value in given.items():
            param = by_name.get(key)
            if param is None:
                fail(f"{where}(): no parameter {key!r} (has {sorted(by_name)})")
            elif param.type == 'ENUM' and isinstance(value, str) and not param.is_enum_flag:
                if value not in param.enum_items.keys():
                    fail(f"{where}(): {key}={value!r} is not one of its values")
        for param in params:
            if param.is_required and param.identifier not in given:
                fail(f"{where}(): required {param.identifier!r} missing")
        if name in ("prop", "prop_menu_enum", "prop_tabs_enum", "props_enum",
                    "prop_decorator"):
            data, prop = given.get("data"), given.get("property")
            rna = getattr(data, "bl_rna", None)
            if rna is None or prop not in rna.properties:
                fail(f"{where}(): {type(data).__name__} has no property {prop!r}")
        self._calls.append((name, given))
        if any(p.is_output for p in function.parameters):
            return StubLayout(self._where, self._calls)
        return None


def draw_panel(cls, context, calls):
    """poll, then draw_header and draw with stub layouts; True when the panel showed."""
    if hasattr(cls, "poll") and not cls.poll(context):
        return False
    for method in ("draw_header", "draw_header_preset", "draw"):
        fn = getattr(cls, method, None)
        if fn is None:
            continue
        panel = SimpleNamespace(layout=StubLayout(f"{cls.__name__}.{method}", calls),
                                bl_space_type=cls.bl_space_type)
        try:
            fn(panel, context)
        except Exception:
            fail(f"{cls.__name__}.{method} raised:\n{traceback.format_exc()}")
    return True


def contexts(scene):
    """Contexts that between them reach every branch of every panel."""
    world_nodes = scene.world or bpy.data.worlds.new("World")
    world_nodes.use_nodes = True
    world_plain = bpy.data.worlds.new("Plain")
    world_plain.use_nodes = False
    mat_nodes = bpy.data.materials.new("Nodes")
    mat_nodes.use_nodes = True
    mat_plain = bpy.data.materials.new("Plain")
    mat_plain.use_nodes = False
    lights = []
    for kind in ("POINT", "SPOT", "SUN", "AREA"):
        shapes = ("SQUARE", "RECTANGLE", "DISK", "ELLIPSE") if kind == "AREA" else (None,)
        for shape in shapes:
            data = bpy.data.lights.new(f"{kind}{shape or ''}", kind)
            if shape:
                data.shape = shape
            lights.append(data)
    for indirect in (True, False):
        for i, light in enumerate(lights):
            yield SimpleNamespace(
                engine="RSM", scene=scene, light=light,
                material=(mat_nodes, mat_plain)[i % 2],
                world=(world_nodes, world_plain)[i % 2],
                view_layer=scene.view_layers[0],  # the View Layer > Passes panels
                object=None, mesh=None), indirect


def check_panels(ui):
    scene = bpy.context.scene
    shown = {cls.__name__: 0 for cls in ui.classes}
    calls = []
    for context, indirect in contexts(scene):
        scene.rsm.indirect = indirect
        for preset in (ui.presets.PRESETS[0]["id"], ui.presets.CUSTOM):
            if preset == ui.presets.CUSTOM:
                scene.rsm.samples += 1
            else:
                scene.rsm.preset = preset
            for cls in ui.classes:
                if draw_panel(cls, context, calls):
                    shown[cls.__name__] += 1
    for name, count in shown.items():
        if not count:
            fail(f"{name}: poll() never true, draw never checked")
    props = sum(1 for name, _ in calls if name == "prop")
    other = SimpleNamespace(engine="CYCLES", scene=scene, light=bpy.data.lights[0],
                            material=None, world=scene.world, view_layer=scene.view_layers[0])
    for cls in ui.classes:
        if cls.poll(other):
            fail(f"{cls.__name__} shows for Cycles")
    return len(shown), props


def check_registration(ui):
    names = {cls.__name__ for cls in ui.classes}
    for cls in ui.classes:
        if not hasattr(bpy.types, cls.__name__):
            fail(f"{cls.__name__} is not registered")
        parent = getattr(cls, "bl_parent_id", "")
        if parent and (parent not in names or not hasattr(bpy.types, parent)):
            fail(f"{cls.__name__}: parent {parent!r} is not a registered RSM panel")
        if parent:
            parent_cls = getattr(bpy.types, parent, None)
            if parent_cls is not None and parent_cls.bl_context != cls.bl_context:
                fail(f"{cls.__name__}: bl_context {cls.bl_context!r} differs from its parent's")


def check_presets(props, presets):
    rsm = bpy.context.scene.rsm
    others = [p.identifier for p in rsm.bl_rna.properties
              if p.identifier not in ("rna_type", "name", "preset")]
    for preset in presets.PRESETS:
        for key in presets.KEYS:  # start away from every preset
            prop = rsm.bl_rna.properties[key]
            if prop.type == 'BOOLEAN':
                setattr(rsm, key, not bool(preset["settings"].get(key, True)))
            elif prop.type == 'INT':
                setattr(rsm, key, int(prop.hard_min + 1 if prop.hard_min + 1 not in
                                      [p["settings"].get(key) for p in presets.PRESETS]
                                      else prop.hard_min + 3))
            else:
                setattr(rsm, key, 0.111)
        if rsm.preset != presets.CUSTOM:
            fail(f"settings away from every preset read as preset {rsm.preset!r}")
        before = {k: getattr(rsm, k) for k in others}
        rsm.preset = preset["id"]
        after = {k: getattr(rsm, k) for k in others}
        for key in others:
            if key in preset["settings"]:
                want = preset["settings"][key]
                got = after[key]
                same = (abs(got - want) < 1e-6 if isinstance(got, float) else
                        int(got) == int(want))
                if not same:
                    fail(f"preset {preset['id']}: {key} = {got!r}, the file says {want!r}")
            elif after[key] != before[key]:
                fail(f"preset {preset['id']} changed {key} ({before[key]!r} -> "
                     f"{after[key]!r}), which it does not set")
        if rsm.preset != preset["id"]:
            fail(f"preset {preset['id']} reads back as {rsm.preset!r}")
        key = next(iter(preset["settings"]))
        value = getattr(rsm, key)
        setattr(rsm, key, (not value) if isinstance(value, bool) else value + 1)
        if rsm.preset != presets.CUSTOM:
            fail(f"preset {preset['id']} with {key} changed reads as {rsm.preset!r}, "
                 "not Custom")
    settings = props.settings_from_scene(bpy.context.scene)
    for key in presets.KEYS:
        if key not in settings:
            fail(f"preset setting {key!r} is not a setting the core gets")
    return len(presets.PRESETS)


def check_light_and_threads(props, export, core):
    scene = bpy.context.scene
    data = bpy.data.lights.new("Checked", 'SPOT')
    ob = bpy.data.objects.new("Checked", data)
    import numpy as np
    col = {name: i for i, name in enumerate(core.LIGHT_COLUMNS)}
    for use_rsm, map_size in ((True, 0), (False, 128)):
        data.rsm.use_rsm = use_rsm
        data.rsm.map_size = map_size
        row = export.light_row(ob, np.eye(4), fail)
        if row[col["use_rsm"]] != float(use_rsm) or row[col["map_size"]] != map_size:
            fail(f"light.rsm use_rsm={use_rsm}, map_size={map_size} exported as "
                 f"{row[col['use_rsm']]}, {row[col['map_size']]}")
    bpy.data.objects.remove(ob)
    scene.render.threads_mode = 'FIXED'
    scene.render.threads = 1
    if props.settings_from_scene(scene)["threads"] != 1:
        fail("Performance > Threads fixed at 1 does not reach the core")
    scene.render.threads_mode = 'AUTO'
    if props.settings_from_scene(scene)["threads"] != 0:
        fail("Performance > Threads auto-detect does not reach the core as 0 (all cores)")


def main():
    if "--factory-startup" not in sys.argv:
        bpy.ops.wm.read_factory_settings(use_empty=False)
    import rsm_render
    rsm_render.register()
    from rsm_render import core, export, presets, props, ui
    bpy.context.scene.render.engine = "RSM"
    check_registration(ui)
    n_panels, n_props = check_panels(ui)
    n_presets = check_presets(props, presets)
    check_light_and_threads(props, export, core)
    rsm_render.unregister()
    if FAILURES:
        print(f"UI CHECK FAILED: {len(FAILURES)} failures", flush=True)
        return 1
    print(f"UI CHECK OK: {n_panels} panels drawn ({n_props} prop calls checked), "
          f"{n_presets} presets, Blender {bpy.app.version_string}", flush=True)
    return 0


if __name__ == "__main__":
    try:
        code = main()
    except BaseException:
        traceback.print_exc()
        code = 3
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
