"""Quality presets: settings that are points of the measured Pareto front of error against time.

The numbers live in one place, ``presets.json`` beside this file, written by
``bench/accuracy_vs_time.py`` (which picks them from the front of the RSM settings it measured
on the bundled Cornell box, with their time and error there); this module only reads them.
No bpy here: ``apply`` and ``matching`` take any object with the settings as attributes
(``scene.rsm`` in Blender).
"""

import json
import math
import os

PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "presets.json")

CUSTOM = 'CUSTOM'
# The scene.rsm settings a preset may set (the benchmark's swept settings).
KEYS = ("aa_samples", "samples", "map_size", "interpolation", "interp_step", "radius")


def load(path=PATH):
    """The presets document; raises ValueError naming what is wrong with it."""
    with open(path) as f:
        doc = json.load(f)
    presets = doc.get("presets")
    if not isinstance(presets, list) or not presets:
        raise ValueError(f"{path}: no presets")
    for p in presets:
        for field in ("id", "name", "settings", "time_s", "rel_rmse"):
            if field not in p:
                raise ValueError(f"{path}: preset {p.get('id')!r} has no {field!r}")
        unknown = set(p["settings"]) - set(KEYS)
        if unknown or not p["settings"]:
            raise ValueError(f"{path}: preset {p['id']!r} sets {sorted(unknown)}, "
                             f"not settings of {KEYS}")
        if p["id"] == CUSTOM:
            raise ValueError(f"{path}: {CUSTOM} is not a preset name")
    return doc


DOC = load()
PRESETS = DOC["presets"]


def measured(preset, doc=DOC):
    """'0.45 s, 7.6 % from Cycles on the Cornell box at 128 x 128 (2 CPUs)'."""
    w, h = doc.get("resolution", ("?", "?"))
    return (f"{preset['time_s']:.2f} s, {100 * preset['rel_rmse']:.1f} % from Cycles "
            f"on the Cornell box at {w} x {h} ({doc.get('cpus', '?')} CPUs)")


def _describe(settings):
    names = {"aa_samples": "samples", "samples": "gather samples", "map_size": "map size",
             "interp_step": "interpolation step", "radius": "radius"}
    parts = []
    for key in KEYS:
        if key not in settings:
            continue
        value = settings[key]
        if key == "interpolation":
            parts.append("interpolation " + ("on" if value else "off"))
        else:
            parts.append(f"{names[key]} {value:g}")
    return ", ".join(parts)


def tooltip(preset, doc=DOC):
    """What a preset sets and what it measured: the enum item's description."""
    return (f"{_describe(preset['settings'])}. Measured {measured(preset, doc)}; the time "
            "grows with the pixel count")


def enum_items(doc=DOC):
    """EnumProperty items: the presets in the file's order, then Custom."""
    items = [(p["id"], p["name"], tooltip(p, doc), i) for i, p in enumerate(doc["presets"])]
    items.append((CUSTOM, "Custom", "Settings that are none of the presets (change a setting "
                  "to get here; choose a preset to leave)", len(items)))
    return items


def by_id(ident, doc=DOC):
    for p in doc["presets"]:
        if p["id"] == ident:
            return p
    raise KeyError(ident)


def _same(a, b):
    if isinstance(b, float) or isinstance(a, float):
        return math.isclose(float(a), float(b), rel_tol=1e-6, abs_tol=1e-6)
    return int(a) == int(b)


def matching(settings, doc=DOC):
    """The id of the first preset whose every setting the object has, else CUSTOM."""
    for p in doc["presets"]:
        if all(_same(getattr(settings, k), v) for k, v in p["settings"].items()):
            return p["id"]
    return CUSTOM


def apply(settings, ident, doc=DOC):
    """Set the preset's settings on the object (CUSTOM leaves it as it is)."""
    if ident == CUSTOM:
        return
    for key, value in by_id(ident, doc)["settings"].items():
        current = getattr(settings, key)
        setattr(settings, key, type(current)(value))
